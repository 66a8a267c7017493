// Reading and checking the inputs: PCD clouds and joint-state YAML (the `rostopic echo` format), and the
// screening that every cloud passes before any search.
#pragma once

#include "virtual_sensor_calibration/core/common.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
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

/// The median distance from the sensor of the cloud's usable points (sampleUsablePoints) that are not at the origin
/// (where some drivers put a pixel without a return); 0 without one.
double medianRangeM(const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// From this median range (m) on, a cloud is not a depth camera's in metres: a robot cell's camera sees a few
/// metres, a cloud in millimetres (or centimetres) thousands (hundreds).
constexpr double kMaxMedianRangeM = 50.0;

/// Throws InputError naming `what` (e.g. "frame 0"; nothing when empty) when the cloud's median range is beyond
/// kMaxMedianRangeM.
void checkMetricUnits(const pcl::PointCloud<pcl::PointXYZ>& cloud, const std::string& what);

/// The x, y and z of a PointCloud2-like record (sensor_msgs::PointCloud2, pcl::PCLPointCloud2: the same members
/// `fields`, `width`, `height`, `point_step`, `row_step`, `data`, `is_bigendian`), float32 or float64, as a cloud
/// of the same width and height. Throws InputError, naming the field or the sizes, when x, y or z is missing, of
/// another type or outside point_step, when the record is big-endian, or when its data do not hold its points.
template <class PointCloud2>
pcl::PointCloud<pcl::PointXYZ>::Ptr xyzCloudFromRecord(const PointCloud2& record);

/// Loads a PCD with x y z fields of float32 or float64 (ascii, binary or binary_compressed; organized or not).
/// Throws InputError naming the file when it cannot be read, has no x y z, or has no finite point.
pcl::PointCloud<pcl::PointXYZ>::Ptr loadCloudPcd(const std::string& path);

/// Reads `name: [...]` and `position: [...]` (other keys ignored; a `header:` and a trailing `---` are fine).
/// Throws InputError naming the file on missing keys, lengths that differ or non-finite positions.
JointPositions loadJointsYaml(const std::string& path);

/// The `rostopic echo` form of a joint state.
std::string jointsYaml(const std::vector<std::string>& names, const std::vector<double>& positions);

/// Throws InputError naming `what` and every joint that the model does not know.
void checkJointNames(const JointPositions& joints, const std::vector<std::string>& known_joints, const std::string& what);

// ---- template definitions ----------------------------------------------------------------------------------

namespace detail
{
/// Datatype codes of sensor_msgs::PointField and pcl::PCLPointField (the same numbers).
constexpr std::uint8_t kFloat32 = 7, kFloat64 = 8;
}  // namespace detail

template <class PointCloud2>
pcl::PointCloud<pcl::PointXYZ>::Ptr xyzCloudFromRecord(const PointCloud2& record)
{
  const char* names[3] = {"x", "y", "z"};
  std::uint32_t offset[3];
  bool wide[3];
  for (int a = 0; a < 3; ++a)
  {
    const auto field = std::find_if(record.fields.begin(), record.fields.end(),
                                    [&](const auto& f) { return f.name == names[a]; });
    if (field == record.fields.end())
      throw InputError("cloud has no x, y and z fields");
    if (field->datatype != detail::kFloat32 && field->datatype != detail::kFloat64)
      throw InputError(std::string("cloud field '") + names[a] + "' is not float32 or float64");
    wide[a] = field->datatype == detail::kFloat64;
    offset[a] = field->offset;
    if (static_cast<std::size_t>(field->offset) + (wide[a] ? 8 : 4) > record.point_step)
      throw InputError(std::string("cloud field '") + names[a] + "' lies outside point_step");
  }
  if (record.is_bigendian)
    throw InputError("big-endian clouds are not supported");
  const std::size_t points = static_cast<std::size_t>(record.width) * record.height;
  if (points > 0 && (record.point_step == 0 ||
                     record.row_step < static_cast<std::size_t>(record.width) * record.point_step ||
                     record.data.size() < static_cast<std::size_t>(record.row_step) * record.height))
    throw InputError("cloud data (" + std::to_string(record.data.size()) + " bytes) does not match width " +
                     std::to_string(record.width) + ", height " + std::to_string(record.height) + ", point_step " +
                     std::to_string(record.point_step) + ", row_step " + std::to_string(record.row_step));
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->width = record.width;
  cloud->height = record.height;
  cloud->is_dense = false;
  cloud->points.resize(points);
  for (std::uint32_t r = 0; r < record.height; ++r)
  {
    const std::uint8_t* row = record.data.data() + static_cast<std::size_t>(r) * record.row_step;
    for (std::uint32_t c = 0; c < record.width; ++c)
    {
      const std::uint8_t* p = row + static_cast<std::size_t>(c) * record.point_step;
      float* q = cloud->points[static_cast<std::size_t>(r) * record.width + c].data;
      for (int a = 0; a < 3; ++a)
        if (wide[a])
        {
          double v;
          std::memcpy(&v, p + offset[a], 8);
          q[a] = static_cast<float>(v);
        }
        else
          std::memcpy(&q[a], p + offset[a], 4);
    }
  }
  return cloud;
}

}  // namespace virtual_sensor_calibration
