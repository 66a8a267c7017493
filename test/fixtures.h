// The stored fixtures in test/data (written by the package's `simulate` tool with Kinect V2 noise; see
// test/data/README.md) and the error measures the calibration tests share.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/frame_io.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <memory>
#include <string>

namespace vsc_test
{
namespace vsc = virtual_sensor_calibration;

inline std::string dataDir() { return std::string(VSC_SOURCE_DIR) + "/test/data/"; }

/// The `xyz_rpy:` line of a fixture's NAME_truth.yaml: the cloud frame's pose in base_link.
inline Eigen::Isometry3d readTruth(const std::string& path)
{
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line))
  {
    const std::string key = "xyz_rpy:";
    if (line.compare(0, key.size(), key) != 0)
      continue;
    std::string value = line.substr(key.size());
    value.erase(std::remove(value.begin(), value.end(), '"'), value.end());
    return vsc::parseXyzRpy(value, path);
  }
  throw vsc::InputError(path + ": no xyz_rpy line");
}

inline std::shared_ptr<vsc::RobotModel> sia5()
{
  static auto model = vsc::RobotModel::fromUrdfFile(std::string(VSC_SOURCE_DIR) + "/urdf/sia5.urdf");
  return model;
}

/// A stored frame: `stem`.pcd and its joints `stem`.yaml.
inline vsc::CalibrationFrame frame(const std::string& stem)
{
  return {vsc::loadCloudPcd(dataDir() + stem + ".pcd"), vsc::loadJointsYaml(dataDir() + stem + ".yaml")};
}

/// The ground-truth T_base_camera of a fixture set, from `set`_truth.yaml.
inline Eigen::Isometry3d truth(const std::string& set) { return readTruth(dataDir() + set + "_truth.yaml"); }

/// An organized cloud as a driver makes it from a depth image: each pixel's point moved onto the ray through the
/// pixel's centre, its depth (z) kept. The simulated sensor's rays pass through jittered points of their pixels.
inline void putPointsOnTheirRays(pcl::PointCloud<pcl::PointXYZ>& cloud, const vsc::CameraIntrinsics& K)
{
  for (int v = 0; v < static_cast<int>(cloud.height); ++v)
    for (int u = 0; u < static_cast<int>(cloud.width); ++u)
    {
      auto& p = cloud.at(u, v);
      if (std::isfinite(p.z))
        p = pcl::PointXYZ(static_cast<float>((u - K.cx) / K.fx * p.z), static_cast<float>((v - K.cy) / K.fy * p.z), p.z);
    }
}

inline double errorMm(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b)
{
  return (a.translation() - b.translation()).norm() * 1e3;
}
inline double errorDeg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b)
{
  return vsc::rotationAngleRad(a.linear(), b.linear()) * vsc::kRadToDeg;
}
}  // namespace vsc_test
