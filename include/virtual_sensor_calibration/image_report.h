// Pictures for people: PNG writing, simple charts, and residual images of a calibration (the real points
// projected into the camera image, coloured by their distance to the virtual robot surface).
#pragma once

#include "virtual_sensor_calibration/robot_model.h"
#include "virtual_sensor_calibration/virtual_sensor.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
struct RgbImage
{
  RgbImage(int w, int h, std::array<std::uint8_t, 3> background = {255, 255, 255});
  int width, height;
  std::vector<std::uint8_t> rgb;
  void set(int x, int y, std::array<std::uint8_t, 3> c);
  void fillRect(int x0, int y0, int x1, int y1, std::array<std::uint8_t, 3> c);
  void line(int x0, int y0, int x1, int y1, std::array<std::uint8_t, 3> c);
  /// Text in a small built-in 5 x 7 font (digits, letters, a few signs), `scale` pixels per dot.
  void text(int x, int y, const std::string& s, std::array<std::uint8_t, 3> c, int scale = 1);
};

/// Writes an 8-bit RGB PNG. Throws InputError naming the file on failure.
void writePng(const std::string& path, const RgbImage& image);

struct ResidualImageStats
{
  int robot_points = 0;     ///< real points within 5 cm of the virtual surface
  double median_mm = 0.0;   ///< their median distance
};

/// Real points (camera frame) drawn at their pixels: green (0 mm) through yellow (10 mm) to red (>= 20 mm) by
/// distance to the virtual visible surface from T_base_camera; points farther than 5 cm are grey.
RgbImage residualImage(const RobotModel& model, const PosedRobot& posed, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                       const Eigen::Isometry3d& T_base_camera, const CameraIntrinsics& intrinsics,
                       const std::string& title, ResidualImageStats* stats = nullptr);

}  // namespace virtual_sensor_calibration
