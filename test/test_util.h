// Helpers shared by the gtests: a self-removing temporary directory, file writers for mesh fixtures,
// and geometric checks on triangle meshes.
#pragma once

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/mesh.h"

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

namespace vsc_test
{
namespace fs = std::filesystem;

class TempDir
{
public:
  TempDir()
  {
    const char* tmp = std::getenv("TMPDIR");
    std::string pattern = std::string(tmp && *tmp ? tmp : "/tmp") + "/vsc_test_XXXXXX";
    std::vector<char> buf(pattern.begin(), pattern.end());
    buf.push_back('\0');
    if (!mkdtemp(buf.data()))
      throw std::runtime_error("mkdtemp failed for " + pattern);
    path_ = buf.data();
  }
  ~TempDir()
  {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::string& path() const { return path_; }
  std::string file(const std::string& relative) const { return path_ + "/" + relative; }

private:
  std::string path_;
};

inline void writeFile(const std::string& path, const std::string& content)
{
  fs::create_directories(fs::path(path).parent_path());
  std::ofstream out(path, std::ios::binary);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  if (!out)
    throw std::runtime_error("cannot write " + path);
}

using Tri = std::array<Eigen::Vector3f, 3>;

// A right tetrahedron with legs a, b, c along x, y, z from the origin; faces wind counter-clockwise seen
// from outside. Its edge lengths differ on every axis, so an axis swap or flip changes its bounds.
constexpr float kTetA = 0.1f, kTetB = 0.2f, kTetC = 0.3f;
// 0.5 (ab + ac + bc) + 0.5 |(bc, ac, ab)| = 0.055 + 0.035
constexpr double kTetArea = 0.09;

inline std::vector<Tri> tetrahedron(float scale = 1.0f, const Eigen::Vector3f& offset = Eigen::Vector3f::Zero())
{
  const Eigen::Vector3f o = offset;
  const Eigen::Vector3f a = offset + Eigen::Vector3f(kTetA * scale, 0, 0);
  const Eigen::Vector3f b = offset + Eigen::Vector3f(0, kTetB * scale, 0);
  const Eigen::Vector3f c = offset + Eigen::Vector3f(0, 0, kTetC * scale);
  return {Tri{o, b, a}, Tri{o, a, c}, Tri{o, c, b}, Tri{a, b, c}};
}

inline Eigen::Vector3f faceNormal(const Tri& t) { return (t[1] - t[0]).cross(t[2] - t[0]).normalized(); }

inline std::string binaryStl(const std::vector<Tri>& tris, const std::string& header_text = "binary stl fixture")
{
  std::string data(80, ' ');
  std::memcpy(&data[0], header_text.data(), std::min<std::size_t>(header_text.size(), 80));
  const auto count = static_cast<std::uint32_t>(tris.size());
  data.append(reinterpret_cast<const char*>(&count), 4);
  for (const auto& t : tris)
  {
    const Eigen::Vector3f n = faceNormal(t);
    float f[12] = {n.x(), n.y(), n.z()};
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k)
        f[3 + 3 * i + k] = t[i][k];
    data.append(reinterpret_cast<const char*>(f), sizeof(f));
    const std::uint16_t attributes = 0;
    data.append(reinterpret_cast<const char*>(&attributes), 2);
  }
  return data;
}

inline std::string asciiStl(const std::vector<Tri>& tris)
{
  std::string s = "solid fixture\n";
  for (const auto& t : tris)
  {
    const Eigen::Vector3f n = faceNormal(t);
    s += "  facet normal " + std::to_string(n.x()) + " " + std::to_string(n.y()) + " " + std::to_string(n.z()) + "\n";
    s += "    outer loop\n";
    for (const auto& v : t)
      s += "      vertex " + std::to_string(v.x()) + " " + std::to_string(v.y()) + " " + std::to_string(v.z()) + "\n";
    s += "    endloop\n  endfacet\n";
  }
  s += "endsolid fixture\n";
  return s;
}

inline Eigen::Vector3d centroid(const virtual_sensor_calibration::TriangleMesh& m)
{
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& v : m.vertices)
    c += v.cast<double>();
  return c / static_cast<double>(std::max<std::size_t>(m.vertices.size(), 1));
}

// Every face of a convex mesh, wound as documented, has a normal pointing away from the centroid.
inline ::testing::AssertionResult normalsPointOutwards(const virtual_sensor_calibration::TriangleMesh& m)
{
  if (m.triangles.empty())
    return ::testing::AssertionFailure() << "mesh has no triangles";
  const Eigen::Vector3d c = centroid(m);
  for (std::size_t i = 0; i < m.triangles.size(); ++i)
  {
    const auto& t = m.triangles[i];
    const Eigen::Vector3d v0 = m.vertices[t[0]].cast<double>(), v1 = m.vertices[t[1]].cast<double>(),
                          v2 = m.vertices[t[2]].cast<double>();
    const Eigen::Vector3d n = (v1 - v0).cross(v2 - v0);
    const Eigen::Vector3d out = (v0 + v1 + v2) / 3.0 - c;
    if (n.norm() < 1e-12)
      return ::testing::AssertionFailure() << "triangle " << i << " is degenerate";
    if (n.dot(out) <= 0.0)
      return ::testing::AssertionFailure() << "triangle " << i << " faces inwards: normal " << n.transpose()
                                           << ", centroid offset " << out.transpose();
  }
  return ::testing::AssertionSuccess();
}

// Captures core log lines for the lifetime of the object, then restores a stderr sink.
class LogCapture
{
public:
  LogCapture()
  {
    virtual_sensor_calibration::setLogSink([this](virtual_sensor_calibration::LogLevel level, const std::string& msg) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (level == virtual_sensor_calibration::LogLevel::Warn)
        warnings_.push_back(msg);
    });
  }
  ~LogCapture()
  {
    virtual_sensor_calibration::setLogSink([](virtual_sensor_calibration::LogLevel level, const std::string& msg) {
      if (level >= virtual_sensor_calibration::LogLevel::Warn)
        std::fprintf(stderr, "[%s] %s\n", level == virtual_sensor_calibration::LogLevel::Warn ? "warn" : "error",
                     msg.c_str());
    });
  }
  LogCapture(const LogCapture&) = delete;
  LogCapture& operator=(const LogCapture&) = delete;

  std::vector<std::string> warnings() const
  {
    std::lock_guard<std::mutex> lock(mutex_);
    return warnings_;
  }
  std::size_t countContaining(const std::string& text) const
  {
    std::size_t n = 0;
    for (const auto& w : warnings())
      n += w.find(text) != std::string::npos;
    return n;
  }

private:
  mutable std::mutex mutex_;
  std::vector<std::string> warnings_;
};

}  // namespace vsc_test

// Expects `statement` to throw InputError whose message contains every one of the given strings.
#define EXPECT_INPUT_ERROR(statement, ...)                                                                  \
  do                                                                                                        \
  {                                                                                                         \
    try                                                                                                     \
    {                                                                                                       \
      statement;                                                                                            \
      ADD_FAILURE() << "expected InputError from: " #statement;                                             \
    }                                                                                                       \
    catch (const virtual_sensor_calibration::InputError& e)                                                 \
    {                                                                                                       \
      const std::string what_ = e.what();                                                                   \
      for (const std::string& needle_ : std::vector<std::string>{__VA_ARGS__})                              \
        EXPECT_NE(what_.find(needle_), std::string::npos) << "message \"" << what_ << "\" lacks \"" << needle_ \
                                                          << "\"";                                          \
    }                                                                                                       \
    catch (const std::exception& e)                                                                         \
    {                                                                                                       \
      ADD_FAILURE() << "expected InputError, got another exception: " << e.what();                          \
    }                                                                                                       \
  } while (0)
