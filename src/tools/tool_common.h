// Small helpers shared by the command-line tools: argument parsing, JSON text and pose printing.
#pragma once

#include "virtual_sensor_calibration/core/common.h"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
namespace tools
{
/// Minimal JSON object writer; keys keep insertion order.
class Json
{
public:
  Json& add(const std::string& key, double v)
  {
    std::ostringstream o;
    if (std::isfinite(v))
    {
      o.precision(10);
      o << v;
    }
    else
      o << "null";
    return raw(key, o.str());
  }
  Json& add(const std::string& key, int v) { return raw(key, std::to_string(v)); }
  Json& add(const std::string& key, bool v) { return raw(key, v ? "true" : "false"); }
  Json& add(const std::string& key, const std::string& v) { return raw(key, quote(v)); }
  Json& add(const std::string& key, const char* v) { return raw(key, quote(v)); }
  Json& add(const std::string& key, const std::vector<double>& v)
  {
    std::ostringstream o;
    o.precision(10);
    o << "[";
    for (std::size_t i = 0; i < v.size(); ++i)
    {
      o << (i ? ", " : "");
      if (std::isfinite(v[i]))
        o << v[i];
      else
        o << "null";
    }
    o << "]";
    return raw(key, o.str());
  }
  Json& add(const std::string& key, const Json& v) { return raw(key, v.str()); }
  Json& raw(const std::string& key, const std::string& value)
  {
    body_ += (body_.empty() ? "" : ", ") + quote(key) + ": " + value;
    return *this;
  }
  std::string str() const { return "{" + body_ + "}"; }

  static std::string quote(const std::string& s)
  {
    std::string out = "\"";
    for (char c : s)
    {
      if (c == '"' || c == '\\')
        out += '\\', out += c;
      else if (c == '\n')
        out += "\\n";
      else if (static_cast<unsigned char>(c) < 0x20)
        out += ' ';
      else
        out += c;
    }
    return out + "\"";
  }

private:
  std::string body_;
};

inline std::vector<double> toVector(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
inline std::vector<double> quaternionXyzw(const Eigen::Matrix3d& R)
{
  const Eigen::Quaterniond q(R);
  return {q.x(), q.y(), q.z(), q.w()};
}

inline std::string poseText(const Eigen::Isometry3d& T)
{
  const Eigen::Vector3d t = T.translation();
  const Eigen::Vector3d rpy = rpyFromRotation(T.linear());
  char buf[160];
  std::snprintf(buf, sizeof(buf), "xyz (%.4f, %.4f, %.4f) m, rpy (%.4f, %.4f, %.4f) rad", t.x(), t.y(), t.z(), rpy.x(),
                rpy.y(), rpy.z());
  return buf;
}

/// Optical frame (z forward, x right, y down) in a camera body frame (x forward, y left, z up).
inline Eigen::Isometry3d T_body_optical() { return poseFromXyzRpy({0, 0, 0}, {-M_PI / 2, 0, -M_PI / 2}); }


}  // namespace tools
}  // namespace virtual_sensor_calibration

#include <string>

namespace virtual_sensor_calibration
{
namespace tools
{
/// The number in `text` for the option `what`, within [min_value, max_value]; InputError naming both otherwise.
inline double parseNumber(const std::string& text, const std::string& what, double min_value, double max_value)
{
  std::size_t used = 0;
  double value = 0.0;
  try
  {
    value = std::stod(text, &used);
  }
  catch (const std::exception&)
  {
    used = 0;
  }
  if (used == 0 || used != text.size() || !(value >= min_value && value <= max_value))
    throw InputError(what + " '" + text + "': expected a number in [" + std::to_string(min_value) + ", " +
                     std::to_string(max_value) + "]");
  return value;
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
