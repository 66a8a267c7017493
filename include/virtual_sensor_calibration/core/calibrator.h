// The calibration: preprocessing, ICP against the virtual scan, the outer re-scan loop, multi-frame,
// coarse initialisation, quality and observability.
//
// Frames: `base` is the robot model's base frame; `camera` is the frame of the clouds (an optical
// frame, z forward). The result is T_base_camera. The real cloud is ICP's source (in the camera frame,
// moved by the estimate), the virtual scan its target (base frame).
#pragma once

#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/settings.h"
#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <array>
#include <memory>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
/// One view of the fixed camera: a cloud in the camera frame and the joint positions at its stamp.
struct CalibrationFrame
{
  pcl::PointCloud<pcl::PointXYZ>::ConstPtr cloud;
  JointPositions joints;
  /// The joints' velocities at the stamp, rad/s (m/s for a prismatic joint); empty or absent joints: still.
  /// With estimate_time_offset, the robot the cloud saw is taken at joints + velocity * time_offset_s.
  JointPositions joint_velocities = {};
};

/// Milliseconds spent per stage (sums over frames, rescans and hypotheses). Stages that run beside each other on
/// threads (one frame's virtual scan beside its crop) each count their own time, so the stages may add up to more
/// than `total`.
struct StageTimings
{
  double forward_kinematics = 0.0;
  double virtual_scan = 0.0;
  double preprocess = 0.0;
  double registration = 0.0;
  double total = 0.0;
};

struct Observability
{
  /// Eigenvalues of the 6 x 6 information matrix of the final point-to-plane problem, ascending,
  /// per correspondence; rotations scaled by the scene radius so all six are in m^2.
  std::array<double, 6> eigenvalues{};
  double ratio = 0.0;  ///< smallest / largest
  bool weak = false;
  std::string weak_direction;  ///< e.g. "rotation about base axis (0.00, 0.00, 1.00)"
};

/// Predicted 1-sigma uncertainty of the estimate: the inverse of the information matrix of the final
/// registration problem, scaled by the residual variance. Zero (valid = false) when not computed.
struct PoseUncertainty
{
  bool valid = false;
  /// Covariance of a small motion (rotation vector about the scene centre, rad; then translation, m),
  /// expressed in the base frame.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  double translation_m = 0.0;  ///< 1-sigma of the camera centre, RSS of the three axes
  double rotation_rad = 0.0;   ///< 1-sigma of the orientation, RSS of the three axes
  double displacement_m = 0.0;  ///< 1-sigma displacement at the robot: RMS over the robot's own points
};

/// One joint's encoder offset: the position to add to the reported joint position so that the model matches the
/// data. Held at 0 (estimated = false) when the frames do not observe it.
struct JointOffsetEstimate
{
  std::string joint;
  bool estimated = false;
  /// The frames tell it well enough (to half its prior's sigma); one observable yet held was not told apart from 0.
  bool observable = false;
  double offset_rad = 0.0;  ///< rad (m for a prismatic joint)
  double sigma_rad = 0.0;   ///< 1-sigma; for a joint held at 0, the sigma the frames would have given it
  /// For a joint held at 0: the change of the robot's pose that would have made it observable (empty if none found).
  std::string observability_hint;
};

/// What the model gets wrong, estimated beside the camera pose by the last refinement (see settings.h:
/// estimate_depth_offset, estimate_depth_scale, estimate_time_offset, estimate_joint_offsets). Each depth z of the
/// cloud is taken as depth_scale * z + depth_offset_m; the robot a cloud saw as the one at the cloud's stamp +
/// time_offset_s.
///
/// Each quantity is `estimated` when asked for, and `observed` when the frames tell it better than its prior (its
/// sigma, with the model's error between links counted, below the prior's). One not observed is held at 0 (1 for
/// the scale) and its sigma is the one the frames would have given it (0 for a time offset from a still robot).
struct ModelCorrections
{
  bool depth_offset_estimated = false, depth_offset_observed = false;
  double depth_offset_m = 0.0, depth_offset_sigma_m = 0.0;
  bool depth_scale_estimated = false, depth_scale_observed = false;
  double depth_scale = 1.0, depth_scale_sigma = 0.0;
  bool time_offset_estimated = false;
  bool time_offset_observed = false;
  double time_offset_s = 0.0, time_offset_sigma_s = 0.0;
  std::vector<JointOffsetEstimate> joints;  ///< every active joint, in the model's order (empty: not estimated)
};

/// The robot pose that would help the calibration most as its next view (see suggestNextPose).
struct PoseSuggestion
{
  bool valid = false;
  JointPositions joints;  ///< the suggested pose
  std::string change;  ///< how to reach it, e.g. "joint_r +28.6 deg from the pose of frame 2"
  double camera_sigma_m = 0.0;  ///< predicted 1-sigma at the camera centre, now ...
  double camera_sigma_after_m = 0.0;  ///< ... and with a view at the suggested pose
  double displacement_m = 0.0;  ///< predicted 1-sigma displacement at the robot (RMS over its points seen), now ...
  double displacement_after_m = 0.0;  ///< ... and with the view: the suggestion makes this the smallest
  std::vector<std::string> newly_observable;  ///< unknowns held at 0 now that the view would make observable
};

/// The one result type of the package.
struct CalibrationResult
{
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_base_camera_initial = Eigen::Isometry3d::Identity();
  bool converged = false;
  /// Every check of the fit passed: converged also needs the predicted uncertainty within the gate.
  bool consistent = false;
  std::string reason;  ///< why not converged (empty when converged)
  double rmse_m = 0.0;  ///< of the inliers, at the result
  double initial_rmse_m = 0.0;  ///< of the inliers, at the initial guess
  double inlier_ratio = 0.0;  ///< inliers / cropped real points, at the result
  double initial_inlier_ratio = 0.0;
  /// ICP fitness score of the last stage, m^2 (0 where no ICP ran: a tracking update of an image).
  double fitness = 0.0;
  /// Independent check in the depth image: of the pixels where the robot should be seen from the result, the
  /// fraction whose real depth agrees, and the fraction where the camera sees through the virtual robot.
  double depth_match_ratio = 0.0;
  double see_through_ratio = 0.0;
  int iterations = 0;  ///< ICP iterations over all stages and rescans
  int rescans = 0;
  int hypotheses = 1;
  int frame_count = 0;
  int source_points = 0;  ///< cropped, downsampled real points over all frames
  int target_points = 0;
  Observability observability;
  PoseUncertainty uncertainty;
  ModelCorrections corrections;
  PoseSuggestion next_pose;  ///< filled by Calibrator::suggestNextPose
  StageTimings ms;
  std::vector<std::string> warnings;
};

/// Intermediate clouds of the last solve, for display (rviz) and reports.
struct CalibrationDebug
{
  pcl::PointCloud<pcl::PointNormal> virtual_cloud_base;  ///< the virtual scan of frame 0, base frame
  pcl::PointCloud<pcl::PointXYZ> cropped_camera;  ///< cropped real points of frame 0, camera frame
};

/// Calibrates clouds of one camera whose intrinsics are given at construction (or by setIntrinsics). An
/// organized cloud of another size than the intrinsics' is an InputError, never a silent misfit.
class Calibrator
{
public:
  Calibrator(std::shared_ptr<const RobotModel> model, const CalibrationSettings& settings,
             const CameraIntrinsics& intrinsics = {});
  ~Calibrator();
  Calibrator(const Calibrator&) = delete;
  Calibrator& operator=(const Calibrator&) = delete;

  /// Full calibration from a rough guess; several frames are solved jointly for one camera pose.
  /// Throws InputError for frames the model cannot use (missing joints, empty cloud).
  CalibrationResult calibrate(const std::vector<CalibrationFrame>& frames, const Eigen::Isometry3d& T_base_camera_guess,
                              CalibrationDebug* debug = nullptr);

  /// A tracking update: one frame, warm-started from the last estimate, no coarse initialisation.
  CalibrationResult track(const CalibrationFrame& frame, const Eigen::Isometry3d& T_base_camera_last,
                          CalibrationDebug* debug = nullptr);

  /// The next robot pose that would help this calibration most (see the free function suggestNextPose): fills
  /// result.next_pose and the observability hints of its held joint offsets.
  void suggestNextPose(const std::vector<CalibrationFrame>& frames, CalibrationResult& result,
                       const std::vector<std::string>& movable_joints = {}) const;

  /// Other intrinsics from now on (the camera's camera_info arrived, or the camera changed resolution).
  void setIntrinsics(const CameraIntrinsics& intrinsics);
  const CameraIntrinsics& intrinsics() const;

  const CalibrationSettings& settings() const { return settings_; }
  const RobotModel& model() const { return *model_; }

private:
  struct Impl;
  std::shared_ptr<const RobotModel> model_;
  CalibrationSettings settings_;
  std::unique_ptr<Impl> impl_;
};

/// The next robot pose that would add the most to a solved calibration: candidate views, each a pose of the
/// frames with one joint moved by `step_rad` either way (within the URDF limits, robot still in view), are compared
/// by what they add to the information of the frames' unknowns (the camera pose and the corrections asked for): the
/// one with the smallest predicted displacement at the robot (the corrections marginalised with their priors). The information is scaled so that
/// the frames alone predict the result's own uncertainty. Each joint offset held at 0 gets an observability_hint:
/// the candidate that would tell it best, and whether that would make it observable. Needs a result with a valid
/// uncertainty (else returns an invalid suggestion). `movable_joints`: only these joints are moved (empty: all).
PoseSuggestion suggestNextPose(const RobotModel& model, const std::vector<CalibrationFrame>& frames,
                               const CameraIntrinsics& intrinsics, const RegistrationSettings& settings,
                               CalibrationResult& result, double step_rad = 0.5,
                               const std::vector<std::string>& movable_joints = {});

/// Indices of the points of an organized or unorganized cloud (camera frame) that lie on the posed robot
/// seen from T_base_camera: within `distance_m` of the virtual visible surface.
std::vector<int> robotPointIndices(const RobotModel& model, const JointPositions& joints,
                                   const pcl::PointCloud<pcl::PointXYZ>& cloud_camera,
                                   const Eigen::Isometry3d& T_base_camera, double distance_m,
                                   const CameraIntrinsics& intrinsics = {});

}  // namespace virtual_sensor_calibration
