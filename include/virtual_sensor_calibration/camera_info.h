// Camera intrinsics for any depth camera: read from a ROS 1 camera_info YAML (camera_calibration_parsers
// format), fitted from an organized cloud, and checked against a cloud's size.
//
// Pixel convention: pixel (u, v) is column u, row v; a point (x, y, z) of the optical frame projects to
// u = fx x / z + cx, v = fy y / z + cy, with pixel centres at integer u, v (as in sensor_msgs/CameraInfo).
#pragma once

#include "virtual_sensor_calibration/virtual_sensor.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <string>

namespace virtual_sensor_calibration
{
/// Where a calibration's intrinsics came from, for logs and results.
enum class IntrinsicsSource
{
  CameraInfo,   ///< a camera_info file or topic
  FittedFromCloud,  ///< fitted from the organized cloud itself
  Parameters    ///< the nominal values (parameters or the Kinect V2 defaults)
};
std::string intrinsicsSourceName(IntrinsicsSource source);

/// Reads `image_width`, `image_height` and `camera_matrix` (`data: [fx 0 cx 0 fy cy 0 0 1]`) of a ROS 1
/// camera_info YAML. A `projection_matrix` is used for fx fy cx cy when it is present (it describes the
/// rectified image that depth clouds are made from). Throws InputError naming the file and the key.
CameraIntrinsics loadCameraInfoYaml(const std::string& path);

/// The same check for values from any source (a topic): positive size and focal lengths, finite centre.
/// Throws InputError naming `what`.
void checkIntrinsics(const CameraIntrinsics& intrinsics, const std::string& what);

struct IntrinsicsFit
{
  bool ok = false;
  CameraIntrinsics intrinsics;
  int points = 0;  ///< valid pixels used
  double rms_px = 0.0;  ///< reprojection residual of those pixels
  std::string reason;  ///< why not ok
};

/// Fits the pinhole model from an organized cloud: every valid pixel (u, v) with its point (x, y, z)
/// gives u = fx x/z + cx and v = fy y/z + cy, solved by least squares. Exact for an undistorted organized
/// cloud; not ok for an unorganized cloud, too few valid pixels, or a residual above `max_rms_px`
/// (a cloud that does not follow a pinhole camera).
IntrinsicsFit fitIntrinsicsFromCloud(const pcl::PointCloud<pcl::PointXYZ>& cloud, double max_rms_px = 1.0);

/// Throws InputError printing both sizes when an organized cloud's size differs from the intrinsics'.
/// Unorganized clouds always pass. `what` names the inputs, e.g. "camera_info 'c.yaml' and cloud 'a.pcd'".
void checkIntrinsicsMatchCloud(const CameraIntrinsics& intrinsics, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                               const std::string& what);

/// "960x540, fx 534.63 fy 534.63 cx 478.08 cy 260.99 px"
std::string describeIntrinsics(const CameraIntrinsics& intrinsics);

}  // namespace virtual_sensor_calibration
