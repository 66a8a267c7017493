#include "yaml_text.h"

#include "virtual_sensor_calibration/core/common.h"

#include <fstream>
#include <iterator>

namespace virtual_sensor_calibration
{
std::string yamlParserHangAt(const std::string& text)
{
  int depth = 0;  // of flow collections
  int line = 1, column = 0;
  char quote = 0;
  bool comment = false;
  char previous = '\n';
  for (std::size_t i = 0; i < text.size(); ++i)
  {
    const char c = text[i];
    ++column;
    if (c == '\n')
    {
      ++line;
      column = 0;
      comment = false;
      previous = c;
      continue;
    }
    if (comment)
      continue;
    if (quote)
    {
      if (c == quote)
      {
        // '' inside a single-quoted scalar is an escaped quote; \" inside a double-quoted one.
        if (quote == '\'' && i + 1 < text.size() && text[i + 1] == '\'')
          ++i, ++column;
        else
          quote = 0;
      }
      else if (quote == '"' && c == '\\' && i + 1 < text.size() && text[i + 1] != '\n')
        ++i, ++column;
      previous = c;
      continue;
    }
    const bool after_space = previous == ' ' || previous == '\t' || previous == '\n';
    if (c == '#' && after_space)
      comment = true;
    else if ((c == '"' || c == '\'') && (after_space || previous == '[' || previous == '{' || previous == ',' ||
                                         previous == ':'))
      quote = c;
    else if (c == '[' || c == '{')
      ++depth;
    else if ((c == ']' || c == '}') && depth > 0)
      --depth;
    else if (c == ':' && depth > 0 && (i + 1 == text.size() || text[i + 1] == ']'))
      return "line " + std::to_string(line) + ", column " + std::to_string(column);
    previous = c;
  }
  return "";
}

YAML::Node loadYamlText(const std::string& text, const std::string& what)
{
  const std::string at = yamlParserHangAt(text);
  if (!at.empty())
    throw InputError(what + ": not valid YAML (at " + at +
                     ": a ':' directly before ']' or the end inside [...] or {...}; quote the value, or write ': ]')");
  try
  {
    return YAML::Load(text);
  }
  catch (const YAML::Exception& e)
  {
    throw InputError(what + ": not valid YAML (" + e.what() + ")");
  }
}

YAML::Node loadYamlFile(const std::string& path, const std::string& what)
{
  std::ifstream in(path, std::ios::binary);
  if (!in)
    throw InputError(what + ": cannot be opened");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad())
    throw InputError(what + ": cannot be read");
  return loadYamlText(text, what);
}
}  // namespace virtual_sensor_calibration
