// The calibration session of one camera: which frames are used, when a calibration runs, and what the
// estimate in force is. It holds the rules that the nodelet and `calibrate --bag` share, with no ROS in it:
//  - a frame is used only when the robot holds still at its stamp (joint velocity within a window), unless the
//    time offset is estimated: frames of a moving robot are then used, with the joint velocities at their stamps;
//  - once mode collects frames at distinct robot poses and calibrates them together, or with what it has
//    after the collect timeout; a rejected calibration collects again;
//  - continuous mode hands every usable frame to the Tracker (single-frame calibration, then tracking).
// Times are seconds on the caller's clock (steady time in the nodelet, message stamps in a bag). Not
// thread-safe: the owner serialises access.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/joint_state_buffer.h"
#include "virtual_sensor_calibration/core/tracker.h"

#include <memory>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
struct SessionOptions
{
  bool continuous = true;  ///< continuous (tracking) or once mode
  bool calibrate_on_start = true;  ///< once mode: collect from the start, or only when asked
  int frames_per_calibration = 1;  ///< frames at distinct poses per calibration (once mode, and the first one)
  double min_pose_change_rad = 0.05;  ///< largest joint change that makes a pose distinct
  double collect_timeout_s = 20.0;  ///< from the first collected frame: then calibrate with what there is
  double max_joint_velocity = 0.05;  ///< rad/s (or m/s): faster and the frame is not used
  double velocity_window_s = 0.2;  ///< either side of a cloud's stamp
  /// Frames of a moving robot are used too, with their joint velocities (set when estimate_time_offset is on).
  bool moving_frames = false;
  /// Positions (rad or m) of joints that the joint states may lack (a gripper driven by a node of its own, a passive
  /// joint): used at a stamp where the joint has no sample of its own. Names that are no active joint of the robot
  /// are an error (checkMissingJointPositions).
  JointPositions missing_joint_positions;
};

/// Throws InputError naming them when `missing_joint_positions` names joints that are not among `active_joints`
/// (the robot's moving, non-mimic joints), or holds a position that is not finite. `what` names the input.
void checkMissingJointPositions(const JointPositions& missing_joint_positions,
                                const std::vector<std::string>& active_joints, const std::string& what);

/// The robot's joints at `stamp_s` (frame.joints), and with moving_frames their velocities there
/// (frame.joint_velocities). A joint of `options.missing_joint_positions` without a sample there takes its given
/// position (and velocity 0). False, with the reason in `problem`, when the joints are not known at that stamp, or,
/// without moving_frames, a joint moves faster than the options allow.
bool frameJointsAt(const JointStateBuffer& joints, const std::vector<std::string>& active_joints, double stamp_s,
                   const SessionOptions& options, CalibrationFrame& frame, std::string& problem);

/// True when `joints` differ from every collected frame's by at least `min_pose_change_rad` in some joint.
bool distinctPose(const std::vector<CalibrationFrame>& collected, const JointPositions& joints,
                  double min_pose_change_rad);

class CalibrationSession
{
public:
  enum class Phase
  {
    Collecting,  ///< gathering frames for a full calibration
    Tracking,    ///< continuous mode: every usable frame goes to the Tracker
    Done         ///< once mode: calibrated
  };

  /// What a frame or a tick did.
  struct Update
  {
    bool ran = false;  ///< a calibration or a tracking update ran: `result` is its result
    bool accepted = false;  ///< and its estimate is now in force
    bool full_calibration = false;  ///< it was a collected (multi-frame) calibration, not a tracking update
    CalibrationResult result;
    std::string status;  ///< one line of what the session is doing now
  };

  CalibrationSession(std::shared_ptr<const RobotModel> model, const CalibrationSettings& settings,
                     const SessionOptions& options, const CameraIntrinsics& intrinsics);
  CalibrationSession(const CalibrationSession&) = delete;  // its tracker refers to its calibrator
  CalibrationSession& operator=(const CalibrationSession&) = delete;

  /// The guess to start from (and to go back to on reset()): the estimate in force, not a result.
  void setInitialGuess(const Eigen::Isometry3d& T_base_cloud);
  /// The intrinsics of the frames to come. Collected frames of another size are dropped.
  void setIntrinsics(const CameraIntrinsics& intrinsics);

  /// A usable frame (robot still, cloud screened and of the intrinsics' size). Collecting: kept when its pose
  /// is distinct from those collected, and the calibration runs once there are enough. Tracking: one update.
  Update addFrame(const CalibrationFrame& frame, double now_s, CalibrationDebug* debug = nullptr);
  /// Calibrates with the frames collected so far when the collect timeout has passed.
  Update tick(double now_s, CalibrationDebug* debug = nullptr);
  /// Starts a new collection now (a calibration asked for), whatever the phase.
  void startCollecting(double now_s);
  /// Back to the initial guess; continuous mode tracks from it, once mode waits to be asked.
  void reset();

  Phase phase() const { return phase_; }
  bool wantsFrames() const { return phase_ != Phase::Done; }
  std::size_t collectedFrames() const { return collected_.size(); }
  const Eigen::Isometry3d& estimate() const { return T_base_cloud_; }
  bool estimateIsResult() const { return estimate_is_result_; }
  const Eigen::Isometry3d& initialGuess() const { return T_base_cloud_initial_; }
  std::string trackerState() const { return Tracker::stateName(tracker_.state()); }
  const Calibrator& calibrator() const { return calibrator_; }
  const SessionOptions& options() const { return options_; }

private:
  Update calibrateCollected(CalibrationDebug* debug);

  std::shared_ptr<const RobotModel> model_;
  SessionOptions options_;
  Calibrator calibrator_;
  Tracker tracker_;
  Phase phase_ = Phase::Collecting;
  std::vector<CalibrationFrame> collected_;
  double collect_start_s_ = 0.0;
  Eigen::Isometry3d T_base_cloud_initial_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_base_cloud_ = Eigen::Isometry3d::Identity();
  bool estimate_is_result_ = false;
};

}  // namespace virtual_sensor_calibration
