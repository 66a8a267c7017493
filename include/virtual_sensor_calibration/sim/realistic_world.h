// A realistic world for judging the calibration on data that its own model and simulator did not make.
//
// The world differs from the robot model that the calibrator is given, in the ways a real cell does:
// - the world robot is the model's link meshes subdivided to >= 100k triangles, its surface pushed along
//   the normal by a smooth field of up to a few mm (one displacement per vertex position: no cracks);
// - geometry the model lacks: a cable along the arm, a gripper at the flange, a second robot of the same
//   model beside it, boxes touching the robot's base, and the cell (table, floor, wall, clutter);
// - joint encoder offsets: the world is posed at the nominal joints plus 0.1-0.3 deg per joint;
// - the camera's true intrinsics differ from the nominal Kinect V2 ones (fx, fy +-1.5 %, cx, cy +-4 px);
// - sensor effects: an axial noise of another form than the calibrator's, quantised depth, a per-pixel
//   fixed pattern, flying pixels at every depth edge (a Kinect V2 without its edge filter), a multipath
//   bias in concave corners, a depth offset of a few mm, lateral jitter, dropouts at grazing angles.
// It is rendered by a ray caster (sim/ray_caster.h), not by the virtual sensor's z-buffer raster.
//
// Frames and units: the world is described in the robot's base frame; the cloud is in the camera's
// optical frame (z forward, x right, y down), metres, organized width x height as the true intrinsics
// say, NaN for no return, x y z computed on the pixel grid with the true intrinsics (as a driver with the
// factory calibration does). Everything random is drawn from seeds: the same seeds give the same bytes.
#pragma once

#include "virtual_sensor_calibration/sim/ray_caster.h"
#include "virtual_sensor_calibration/sim/kinect_simulator.h"
#include "virtual_sensor_calibration/core/robot_model.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
namespace sim
{
/// The realistic sensor's effects. With `enabled` false the render is exact: one ray through each pixel
/// centre, the true depth, only the range limits applied.
struct RealisticSensorSettings
{
  bool enabled = true;
  double min_range_m = 0.5;
  double max_range_m = 4.5;
  /// Axial noise (1 sigma): axial_sigma_base_m + axial_sigma_quadratic_m * (z / 1 m)^2 / cos(incidence),
  /// the cosine held at cos(80 deg) or more; a fraction of the draws has a wider sigma (heavier tails).
  double axial_sigma_base_m = 0.0009;
  double axial_sigma_quadratic_m = 0.0003;
  double axial_outlier_fraction = 0.03;
  double axial_outlier_scale = 4.0;  ///< sigma factor of those draws
  double depth_quantum_m = 0.001;  ///< the depth is reported in steps of this (0: not quantised)
  double fixed_pattern_sigma_m = 0.0005;  ///< per-pixel depth bias, fixed for a camera
  double lateral_sigma_px = 0.35;  ///< 1 sigma of the point of its pixel that a ray goes through
  /// Flying pixels: a pixel with a depth step above flying_edge_m to a neighbour returns a depth between
  /// its own surface and the neighbour's: with flying_rate_adjacent next to the step, flying_rate_second
  /// two pixels from it (nearer its own surface there).
  bool flying_pixels = true;
  double flying_edge_m = 0.03;
  double flying_rate_adjacent = 0.9;
  double flying_rate_second = 0.5;
  /// Multipath: depth pushed back by up to multipath_max_m where another surface within
  /// multipath_radius_m faces this one at more than multipath_min_angle_rad (a concave corner).
  bool multipath = true;
  double multipath_max_m = 0.004;
  double multipath_radius_m = 0.06;
  double multipath_min_angle_rad = 0.6;
  /// Depth offset: the same for every pixel of a camera; size uniform in [min, max], random sign.
  double depth_offset_min_m = 0.002;
  double depth_offset_max_m = 0.004;
  /// Dropouts: a base rate, and at incidence angles from grazing_start_rad (none) to grazing_full_rad (all).
  double random_dropout = 0.005;
  double grazing_start_rad = 1.13;
  double grazing_full_rad = 1.40;
};

struct RealisticWorldSettings
{
  /// The world robot: the model's link meshes subdivided until they have this many triangles in all.
  int min_robot_triangles = 100000;
  /// Its surface offset from the model's along the normal: at most this (a smooth field, mostly 1-2 mm).
  double surface_offset_max_m = 0.0025;
  /// The field's wavelengths, log-uniform between these, in each link's frame: from part-scale detail
  /// (fillets, seams) to link-scale shape error (a cover or casting a little off all over).
  double surface_offset_wavelength_min_m = 0.03;
  double surface_offset_wavelength_max_m = 0.16;

  bool cable = true;  ///< a tube along the arm's links, on their outside, bending at the joints
  double cable_diameter_m = 0.015;
  bool tool = true;  ///< a gripper (body, palm, two fingers) along +z of tool_link
  std::string tool_link = "tool0";  ///< falls back to the last link of the arm's chain when absent
  bool second_robot = true;  ///< the same (world) robot on a pedestal beside this one, random joints
  double second_robot_min_distance_m = 1.0;
  double second_robot_max_distance_m = 1.5;
  int base_clutter_boxes = 3;  ///< boxes on the table touching the robot's base (0 to 4)
  CellSettings cell;  ///< table, floor, wall, and clutter boxes away from the base

  /// Joint encoder offsets: world joint = nominal + offset; |offset| uniform in [min, max], random sign.
  double joint_offset_min_rad = 0.1 * kDegToRad;
  double joint_offset_max_rad = 0.3 * kDegToRad;

  /// The camera's true intrinsics: the nominal ones with fx, fy times 1 + U(-focal_error_max,
  /// focal_error_max) and cx, cy moved by U(-principal_point_error_max_px, +...).
  CameraIntrinsics nominal_intrinsics;
  double focal_error_max = 0.015;
  double principal_point_error_max_px = 4.0;

  RealisticSensorSettings sensor;
};

/// What a pixel's return comes from.
enum class WorldPart : std::uint8_t
{
  None = 0,
  Robot,  ///< the calibrated robot's links (the model's counterpart)
  Cable,
  Tool,
  SecondRobot,
  Environment  ///< table, floor, wall, clutter, pedestal
};

/// The randomness of one fixed camera in the world: drawn once, shared by every frame it sees.
struct RealisticScene
{
  CameraIntrinsics intrinsics;  ///< the camera's true intrinsics
  double depth_offset_m = 0.0;
  double depth_scale = 1.0;  ///< a depth z is reported as depth_scale z + depth_offset_m
  JointPositions joint_offsets_rad;  ///< encoder offsets, per active joint
  Eigen::Isometry3d T_base_second_robot = Eigen::Isometry3d::Identity();
  JointPositions second_robot_joints;
  TriangleMesh extra_environment;  ///< base frame: the boxes touching the base and the second robot's pedestal
  std::uint64_t fixed_pattern_seed = 0;
};

struct RealisticFrame
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;  ///< organized, optical frame, NaN for no return
  std::vector<std::uint8_t> part;  ///< WorldPart of each pixel's ray hit
  std::vector<std::uint8_t> flying;  ///< 1 where the depth mixes two surfaces
  std::vector<std::uint8_t> robot_mask;  ///< 1 where the return is from the robot's links and not flying
  std::vector<float> exact_depth_m;  ///< depth of each pixel's ray hit before the sensor's depth effects
  JointPositions world_joints;  ///< the joints the world robot was posed at (nominal + offsets)
};

class RealisticWorld
{
public:
  /// Builds the world robot's meshes and the static cell once. `seed` fixes the surface field and the
  /// cell's clutter. Throws InputError when the model has no geometry.
  RealisticWorld(std::shared_ptr<const RobotModel> model, const RealisticWorldSettings& settings = {},
                 unsigned seed = 1);

  /// One camera's randomness (intrinsics, depth offset, encoder offsets, second robot, base clutter).
  RealisticScene drawScene(unsigned seed) const;

  /// Renders the world with the robot at `nominal_joints` plus the scene's encoder offsets, seen by the
  /// scene's camera at T_base_camera (its optical frame in the base frame). `seed` draws the per-frame noise.
  RealisticFrame render(const RealisticScene& scene, const JointPositions& nominal_joints,
                        const Eigen::Isometry3d& T_base_camera, unsigned seed) const;

  /// The world robot's link meshes, in link frames, indexed like RobotModel::geometry().
  const std::vector<LinkGeometry>& robotGeometry() const { return robot_geometry_; }
  std::size_t robotTriangleCount() const;
  const RealisticWorldSettings& settings() const { return settings_; }
  const RobotModel& model() const { return *model_; }

private:
  struct CablePoint
  {
    int link = -1;
    Eigen::Vector3d p_link;
  };
  TriangleMesh cableMesh(const PosedRobot& posed) const;

  std::shared_ptr<const RobotModel> model_;
  RealisticWorldSettings settings_;
  unsigned seed_;
  std::vector<LinkGeometry> robot_geometry_;
  std::vector<std::shared_ptr<const MeshBvh>> robot_bvh_;
  std::shared_ptr<const MeshBvh> environment_bvh_;
  std::shared_ptr<const MeshBvh> tool_bvh_;
  int tool_link_ = -1;
  std::vector<CablePoint> cable_points_;
  Eigen::AlignedBox3d base_box_;  ///< the base link's geometry, base frame
};

}  // namespace sim
}  // namespace virtual_sensor_calibration
