// Internal (not installed): YAML text read the same way for every file the package takes.
#pragma once

#include <yaml-cpp/yaml.h>

#include <string>

namespace virtual_sensor_calibration
{
/// The place in `text` where yaml-cpp before 0.7 (Ubuntu 20.04 has 0.6.2) would loop without end, allocating as it
/// goes: an unquoted ':' inside a flow collection that is directly followed by ']' or by the end of the text
/// (`[0.:]`, `[a, b:]`, `{:`). Returns "line L, column C" (1-based), or "" when there is none. Quotes and comments
/// are skipped.
std::string yamlParserHangAt(const std::string& text);

/// YAML::Load of `text`, after yamlParserHangAt: such a text throws InputError("<what>: ..."), on every yaml-cpp
/// release alike. A text that yaml-cpp cannot parse throws InputError("<what>: not valid YAML (<yaml-cpp's
/// message>)"), so every reader words its errors alike.
YAML::Node loadYamlText(const std::string& text, const std::string& what);

/// The same for a file's content. A file that cannot be read throws InputError("<what>: cannot be read").
YAML::Node loadYamlFile(const std::string& path, const std::string& what);
}  // namespace virtual_sensor_calibration
