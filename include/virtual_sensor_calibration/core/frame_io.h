// Reading and checking the inputs: PCD clouds and joint-state YAML (the `rostopic echo` format), and the
// screening that every cloud passes before any search.
#pragma once

#include "virtual_sensor_calibration/core/common.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
/// From this magnitude on (m), a coordinate is not a depth camera's measurement.
constexpr float kMaxCoordinateM = 1e4f;

/// Finite, with every coordinate below kMaxCoordinateM in magnitude (false for NaN, the usual "no return").
inline bool usablePoint(const pcl::PointXYZ& p)
{
  return std::abs(p.x) < kMaxCoordinateM && std::abs(p.y) < kMaxCoordinateM && std::abs(p.z) < kMaxCoordinateM;
}

/// For messages: what makes a point unusable ("NaN, infinite, or beyond 10000 m"), and what screenCloud()
/// replaced ("N points with infinite coordinates or beyond 10000 m").
std::string unusablePointsText();
std::string replacedPointsText(std::size_t replaced);

/// A cloud that every search can take: points that are not usable are NaN, and is_dense says whether any is.
struct ScreenedCloud
{
  pcl::PointCloud<pcl::PointXYZ>::ConstPtr cloud;  ///< the input itself when nothing had to change
  std::size_t usable = 0;  ///< usable points
  std::size_t replaced = 0;  ///< infinite or out-of-range points, now NaN
};

/// Screens a cloud before any search (PCL's kd-tree aborts the process on an infinite point, and its voxel
/// grid passes the whole cloud through when a huge coordinate overflows its indices). Copies only when a point
/// must change or the cloud claims to be dense while it holds NaN. The organization is kept. A large cloud is read
/// on up to `threads` threads.
ScreenedCloud screenCloud(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, int threads = 1);

/// The indices of an even sample of about 4 000 of the cloud's usable points, in order: every k-th index that is
/// usable, or every usable one when that leaves fewer than 100. For figures of a whole cloud (its median range,
/// how its pixels reproject) at a cost that does not grow with the resolution.
std::vector<std::size_t> sampleUsablePoints(const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// The median distance from the sensor of the cloud's usable points (sampleUsablePoints); 0 without one.
double medianRangeM(const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// From this median range (m) on, a cloud is not a depth camera's in metres: a robot cell's camera sees a few
/// metres, a cloud in millimetres (or centimetres) thousands (hundreds).
constexpr double kMaxMedianRangeM = 50.0;

/// Throws InputError naming `what` (e.g. "frame 0") when the cloud's median range is beyond kMaxMedianRangeM.
void checkMetricUnits(const pcl::PointCloud<pcl::PointXYZ>& cloud, const std::string& what);

/// Loads a PCD with float x y z fields (ascii, binary or binary_compressed; organized or not).
/// Throws InputError naming the file when it cannot be read, has no x y z, or has no finite point.
pcl::PointCloud<pcl::PointXYZ>::Ptr loadCloudPcd(const std::string& path);

/// Reads `name: [...]` and `position: [...]` (other keys ignored; a `header:` and a trailing `---` are fine).
/// Throws InputError naming the file on missing keys, lengths that differ or non-finite positions.
JointPositions loadJointsYaml(const std::string& path);

/// The `rostopic echo` form of a joint state.
std::string jointsYaml(const std::vector<std::string>& names, const std::vector<double>& positions);

/// Throws InputError naming `what` and every joint that the model does not know.
void checkJointNames(const JointPositions& joints, const std::vector<std::string>& known_joints, const std::string& what);

}  // namespace virtual_sensor_calibration
