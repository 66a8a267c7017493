// Every tunable of the calibration, with its unit and default, and the single table through which
// both the offline tools (--params YAML) and the nodelet (private ROS parameters) set them.
#pragma once

#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
enum class Downsample
{
  Voxel,
  Uniform,
  None
};

struct PreprocessSettings
{
  /// The sensor's range window (distance from the camera centre). Real points outside it are dropped, and the
  /// model's surfaces outside it are not expected to be seen. The default minimum is below any common depth
  /// camera's own (a Kinect V2's is 0.5 m, a RealSense's 0.1-0.3 m), so a close camera keeps the links near it.
  double min_range_m = 0.1;
  double max_range_m = 4.5;
  double crop_margin_m = 0.10;  ///< around the posed robot's box, seen through the estimate
  bool remove_table_plane = true;
  double plane_distance_m = 0.012;  ///< RANSAC inlier distance of the table plane
  /// Organized clouds: a real pixel at a depth discontinuity is left out (mixed pixels, smeared stereo edges).
  int edge_radius_px = 0;  ///< 0 = off (on the benchmarks it did not help: see docs/BENCHMARKS.md)
  double edge_jump_fraction = 0.02;  ///< a neighbour's depth difference, as a fraction of the depth, that is a jump
  Downsample downsample = Downsample::Voxel;
  double voxel_leaf_m = 0.01;
  int max_points = 1500;  ///< real points per frame after downsampling, random subsample, fixed seed (0 = all)
  bool outlier_removal = false;
  int outlier_mean_k = 10;
  double outlier_stddev = 2.0;
};

enum class IcpMethod
{
  PointToPoint,
  PointToPlane
};

struct RegistrationSettings
{
  IcpMethod method = IcpMethod::PointToPlane;
  /// Coarse-to-fine maximum correspondence distances, metres, one ICP stage each.
  std::vector<double> correspondence_schedule_m{0.06, 0.025, 0.012};  ///< the start hypotheses add 0.15 in front
  double point_to_plane_below_m = 0.07;  ///< stages with a wider correspondence distance use point-to-point
  int max_iterations_per_stage = 12;
  double transformation_epsilon = 1e-8;  ///< squared translation change that ends a stage, m^2 (0.1 mm)
  double max_normal_angle_rad = 1.05;  ///< correspondence rejection by normal compatibility (0 = off)
  double trim_ratio = 0.9;  ///< keep this fraction of the closest correspondences (1 = off)
  /// Last refinement: real pixels paired with the model rendered along the same ray, robustly reweighted
  /// (organized clouds only).
  bool projective_refinement = true;
  /// At most; it stops once its step is well inside the precision its pixels give. On the real LBR Med7 frames
  /// some views take 15 or more, the model walking on as more of its pixels meet the robot.
  int projective_iterations = 20;
  /// A pixel whose real point is farther than this from the model's surface (along its normal) is left out.
  double projective_gate_m = 0.03;
  double robust_scale_floor_m = 0.0005;  ///< the robust scale of the residuals is at least this
  /// What the last refinement estimates beside the pose, each with a zero-mean prior of the given 1-sigma. A
  /// joint's offset is estimated only where the frames tell it better than its prior; otherwise it is held at 0.
  bool estimate_depth_offset = false;
  double depth_offset_prior_m = 0.005;
  bool estimate_depth_scale = false;
  double depth_scale_prior = 0.005;  ///< of (scale - 1)
  /// Camera-to-robot clock offset: the robot a cloud saw is the one at the cloud's stamp + time_offset_s, taken as
  /// joints + velocity * time_offset_s (frames of a moving robot, with their joint velocities).
  bool estimate_time_offset = false;
  double time_offset_prior_s = 0.05;
  bool estimate_joint_offsets = false;
  double joint_offset_prior_rad = 0.005;
  /// Pixels per frame, a regular grid over the model's image; half as many a frame in a solve of several frames.
  int projective_max_points = 10000;
  int max_rescans = 4;  ///< outer loop: re-scan the virtual robot from the corrected estimate
  /// The outer loop stops at a step below both. The last refinement takes the pose on from there: a re-scan moves a
  /// noisy cloud's ICP by about a millimetre either way, and tighter bounds only add re-scans (docs/BENCHMARKS.md).
  double rescan_translation_tolerance_m = 0.002;
  double rescan_rotation_tolerance_rad = 0.00175;
  bool grid_search = true;  ///< nearest neighbours from nanoflann KD-trees (exact within each stage's distance); false: PCL's kd-tree
  double search_epsilon = 0.0;  ///< kd-tree only: approximate neighbours within (1 + this) of the nearest
  bool start_search = true;  ///< refine the guess by a depth-image search before ICP
  /// Threads for the frames of a solve (their crops, the last refinement's renders), a tracking update (its
  /// refinement beside its checks), the start search's candidates and a render of many triangles: 0 one per core
  /// (or OMP_NUM_THREADS when that is set), 1 only the calling thread. The results do not depend on it.
  int threads = 0;
  bool coarse_init = true;  ///< try start hypotheses when the first solution fails the quality gate
  double coarse_rotation_step_rad = 0.25;
  double coarse_translation_step_m = 0.12;
  double coarse_crop_margin_m = 0.30;
};

struct QualitySettings
{
  double inlier_distance_m = 0.01;  ///< a real point within this of the virtual surface is an inlier
  double max_rmse_m = 0.006;  ///< of the inliers
  double min_inlier_ratio = 0.45;  ///< of the cropped real points
  int min_points = 150;  ///< cropped real points needed per frame
  double min_virtual_coverage = 0.2;  ///< fraction of the virtual scan matched by real points
  double depth_tolerance_m = 0.02;  ///< depth difference that still agrees, for the two figures below
  double min_depth_match = 0.5;  ///< fraction of the robot's pixels whose real depth agrees
  double max_see_through = 0.15;  ///< fraction of the robot's pixels where the camera sees through the model
  double weak_observability_ratio = 0.01;  ///< smallest / largest information eigenvalue below this warns
  /// A result whose predicted 1-sigma uncertainty (organized clouds) is above either of these is not trusted:
  /// the views do not pin the pose down to the accuracy asked of a calibration, 5 mm and 0.5 deg. On the
  /// realistic suite the actual error reaches 5 times the predicted one (p95), hence a fifth of each.
  double max_predicted_translation_m = 0.001;  ///< at the camera centre
  double max_predicted_rotation_rad = 0.00175;
  /// After a full calibration, the calibrate tool and the nodelet say which next robot pose would help most
  /// (Calibrator::suggestNextPose), and for each joint offset held at 0 the view that would make it observable.
  bool suggest_next_pose = true;
  double suggestion_step_rad = 0.5;  ///< the candidates: each joint moved by this either way from each frame's pose
};

struct TrackingSettings
{
  double smoothing = 0.5;  ///< weight of a new tracking estimate, (0, 1]
  double bump_rmse_m = 0.006;  ///< residual that counts as a jump
  int bump_frames = 3;  ///< frames above bump_rmse_m before re-calibrating
};

struct CalibrationSettings
{
  VirtualSensorSettings virtual_sensor;
  PreprocessSettings preprocess;
  RegistrationSettings registration;
  QualitySettings quality;
  TrackingSettings tracking;

  /// The original method's pipeline: whole-surface sampling, uniform sampling, point-to-point ICP.
  static CalibrationSettings paperPipeline();
};

/// One tunable: flat name (a YAML key or a private ROS parameter), unit, description and range.
struct ParameterInfo
{
  enum class Type
  {
    Double,
    Int,
    Bool,
    String,
    DoubleList
  };
  std::string name;
  Type type;
  std::string unit;
  std::string description;
  double min_value;
  double max_value;
  std::vector<std::string> choices;  ///< String parameters
};

/// The table of every tunable.
const std::vector<ParameterInfo>& parameterTable();

/// Typed access to a tunable by name. Setters check the range and throw InputError naming the parameter,
/// the value and the allowed range.
void setParameter(CalibrationSettings& settings, const std::string& name, double value);
void setParameter(CalibrationSettings& settings, const std::string& name, const std::string& value);
void setParameter(CalibrationSettings& settings, const std::string& name, const std::vector<double>& value);
/// Current value as text with its unit, for logs.
std::string parameterValueText(const CalibrationSettings& settings, const std::string& name);
double getNumericParameter(const CalibrationSettings& settings, const std::string& name);
std::string getStringParameter(const CalibrationSettings& settings, const std::string& name);
std::vector<double> getListParameter(const CalibrationSettings& settings, const std::string& name);

/// Loads a YAML file of flat `name: value` pairs. Unknown keys and bad values throw InputError.
void loadParametersYaml(const std::string& path, CalibrationSettings& settings);
/// Markdown table of every tunable (for the README).
std::string parameterTableMarkdown();

}  // namespace virtual_sensor_calibration
