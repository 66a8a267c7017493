// Residual images of a calibration for people (calibrate --report): the real points projected into the
// camera image, coloured by their distance to the virtual robot surface, with a colour bar in mm.
// Drawn and written with OpenCV (core, imgproc, imgcodecs). Only the tools link this; the core library and
// the nodelets do not.
#pragma once

#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <opencv2/core.hpp>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <string>

namespace virtual_sensor_calibration
{
namespace tools
{
struct ResidualImageStats
{
  int robot_points = 0;    ///< real points within kRobotDistanceMm of the virtual surface
  double median_mm = 0.0;  ///< their median distance to it
};

/// Distances (mm) of the colour scale: 0 is green, kResidualScaleMm / 2 yellow, kResidualScaleMm and more red.
constexpr double kResidualScaleMm = 20.0;
/// Real points farther than this (mm) from the virtual surface are not the robot: drawn grey by depth.
constexpr double kRobotDistanceMm = 50.0;

/// Real points (camera optical frame, metres) drawn at their pixels, coloured by their distance to the virtual
/// visible surface seen from T_base_camera (green 0 mm, yellow 10 mm, red >= 20 mm; grey: farther than 5 cm,
/// darker when farther from the camera), over a legend panel with the colour bar in mm, `title`, the median
/// distance and the point count. An 8-bit BGR image of the camera's width and its height plus the legend.
cv::Mat residualImage(const RobotModel& model, const PosedRobot& posed, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                      const Eigen::Isometry3d& T_base_camera, const CameraIntrinsics& intrinsics,
                      const std::string& title, ResidualImageStats* stats = nullptr);

/// Writes `image` as PNG. Throws InputError naming the file when it cannot be written.
void writePng(const std::string& path, const cv::Mat& image);

}  // namespace tools
}  // namespace virtual_sensor_calibration
