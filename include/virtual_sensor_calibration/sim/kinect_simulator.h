// A simulated Kinect V2 watching a robot cell: the robot from any URDF at given joint positions, a table
// under it, a floor, a wall behind and clutter boxes on the table, rendered with the sensor's noise.
//
// Frames: the cell is described in the robot's base frame; the output cloud is in the camera's optical
// frame (z forward, x right, y down), metres, organized width x height, NaN where there is no return.
#pragma once

#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cstdint>
#include <vector>

namespace virtual_sensor_calibration
{
struct CellSettings
{
  bool table = true;
  Eigen::Vector3d table_size_m{1.12, 0.68, 0.51};
  Eigen::Vector3d table_centre_xy_m{0.25, 0.0, 0.0};  ///< table-top centre in base x, y (z is ignored)
  bool floor = true;
  bool wall = true;
  double wall_distance_m = 1.2;  ///< wall plane at base x = -wall_distance_m
  int clutter_boxes = 4;
  unsigned clutter_seed = 7;
};

/// Kinect V2 noise model (defaults from published fits; see README).
struct KinectNoiseSettings
{
  bool enabled = true;
  double min_range_m = 0.5;
  double max_range_m = 4.5;
  double lateral_sigma_px = 0.3;
  double flying_pixel_probability = 0.5;  ///< at a depth edge above flying_edge_m
  double flying_edge_m = 0.05;
  double random_dropout = 0.01;
  double grazing_start_rad = 1.2;  ///< dropouts start at this incidence angle ...
  double grazing_full_rad = 1.45;  ///< ... and take every pixel at this one
  double depth_offset_m = 0.0;  ///< systematic offset (temperature drift)
};

/// sigma_z in metres for depth z (m) and incidence angle theta (rad), the Fankhauser et al. fit.
double kinectAxialSigma(double z_m, double theta_rad);

struct SimulatedFrame
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;  ///< organized, optical frame
  std::vector<std::uint8_t> robot_mask;  ///< 1 where the pixel's return comes from the robot
};

class KinectSimulator
{
public:
  KinectSimulator(const RobotModel& model, const CellSettings& cell = {}, const KinectNoiseSettings& noise = {},
                  const CameraIntrinsics& intrinsics = {});

  /// Renders the cell with the robot at `joints`, from the ground-truth camera pose T_base_camera.
  /// Deterministic for a seed.
  SimulatedFrame render(const JointPositions& joints, const Eigen::Isometry3d& T_base_camera, unsigned seed);

  const CameraIntrinsics& intrinsics() const { return intrinsics_; }

private:
  const RobotModel& model_;
  CellSettings cell_;
  KinectNoiseSettings noise_;
  CameraIntrinsics intrinsics_;
  TriangleMesh environment_;
  TriangleScene scene_;
  DepthImage depth_;
  PosedRobot posed_;
};

}  // namespace virtual_sensor_calibration
