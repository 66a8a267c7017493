#include "virtual_sensor_calibration/core/session.h"

#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/result_io.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace virtual_sensor_calibration
{
namespace
{
double maxJointDifference(const JointPositions& a, const JointPositions& b)
{
  double d = 0.0;
  for (const auto& kv : a)
  {
    auto it = b.find(kv.first);
    if (it != b.end())
      d = std::max(d, std::abs(kv.second - it->second));
  }
  return d;
}

std::string describe(const CalibrationResult& r)
{
  char buf[200];
  std::snprintf(buf, sizeof(buf), "from %d frames in %.0f ms: RMSE %.2f mm, inlier ratio %.2f, predicted 1-sigma %.2f mm "
                "at the robot; ", r.frame_count, r.ms.total, r.rmse_m * 1e3, r.inlier_ratio,
                r.uncertainty.displacement_m * 1e3);
  return buf + describePose(r.T_base_camera);
}
}  // namespace

bool distinctPose(const std::vector<CalibrationFrame>& collected, const JointPositions& joints,
                  double min_pose_change_rad)
{
  return std::all_of(collected.begin(), collected.end(), [&](const CalibrationFrame& f) {
    return maxJointDifference(f.joints, joints) >= min_pose_change_rad;
  });
}

void checkMissingJointPositions(const JointPositions& missing_joint_positions,
                                const std::vector<std::string>& active_joints, const std::string& what)
{
  std::string unknown;
  for (const auto& kv : missing_joint_positions)
  {
    if (std::find(active_joints.begin(), active_joints.end(), kv.first) == active_joints.end())
      unknown += (unknown.empty() ? "'" : ", '") + kv.first + "'";
    else if (!std::isfinite(kv.second))
      throw InputError(what + ": the position of joint '" + kv.first + "' is not finite");
  }
  if (!unknown.empty())
  {
    std::string active;
    for (const auto& name : active_joints)
      active += (active.empty() ? "" : ", ") + name;
    throw InputError(what + ": " + unknown + " is no moving joint of the robot (its moving joints: " + active + ")");
  }
}

bool frameJointsAt(const JointStateBuffer& joints, const std::vector<std::string>& active_joints, double stamp_s,
                   const SessionOptions& options, CalibrationFrame& frame, std::string& problem)
{
  frame.joint_velocities.clear();
  // The joints that must come from the joint states; the others take their own sample where they have one.
  std::vector<std::string> reported, optional;  // optional: in missing_joint_positions
  for (const auto& name : active_joints)
    (options.missing_joint_positions.count(name) ? optional : reported).push_back(name);
  frame.joints.clear();
  if (!reported.empty() && !joints.lookup(stamp_s, frame.joints, reported, &problem))
  {
    if (problem.compare(0, 17, "joint states lack") == 0)
      problem += " (the positions of joints that the joint states never carry can be given in "
                 "missing_joint_positions)";
    return false;
  }
  std::vector<std::string> sampled = reported, held;
  for (const auto& name : optional)
  {
    JointPositions one;
    if (joints.lookup(stamp_s, one, {name}))
    {
      frame.joints[name] = one.at(name);
      sampled.push_back(name);
    }
    else
    {
      frame.joints[name] = options.missing_joint_positions.at(name);
      held.push_back(name);
    }
  }
  if (options.moving_frames)
  {
    if (!sampled.empty() && !joints.velocities(stamp_s, frame.joint_velocities, sampled, &problem))
      return false;
    for (const auto& name : held)
      frame.joint_velocities[name] = 0.0;
    return true;
  }
  std::string fastest;
  const double velocity =
      joints.maxVelocity(stamp_s - options.velocity_window_s, stamp_s + options.velocity_window_s, &fastest);
  if (velocity > options.max_joint_velocity)
  {
    char buf[256];
    std::snprintf(buf, sizeof(buf), "robot moving (%s at %.3f rad/s, max_joint_velocity %.3f): frame not used",
                  fastest.c_str(), velocity, options.max_joint_velocity);
    problem = buf;
    return false;
  }
  return true;
}

CalibrationSession::CalibrationSession(std::shared_ptr<const RobotModel> model, const CalibrationSettings& settings,
                                       const SessionOptions& options, const CameraIntrinsics& intrinsics)
    : model_(model),
      options_(options),
      calibrator_(model, settings, intrinsics),
      tracker_(calibrator_, Eigen::Isometry3d::Identity())
{
  phase_ = options_.continuous ? Phase::Tracking : (options_.calibrate_on_start ? Phase::Collecting : Phase::Done);
}

void CalibrationSession::setInitialGuess(const Eigen::Isometry3d& T_base_cloud)
{
  T_base_cloud_initial_ = T_base_cloud;
  T_base_cloud_ = T_base_cloud;
  estimate_is_result_ = false;
  tracker_.reset(T_base_cloud);
}

void CalibrationSession::setIntrinsics(const CameraIntrinsics& intrinsics)
{
  if (sameIntrinsics(intrinsics, calibrator_.intrinsics()))
    return;
  // Frames of another size cannot be solved with these intrinsics; the tracker keeps its estimate.
  if (intrinsics.width != calibrator_.intrinsics().width || intrinsics.height != calibrator_.intrinsics().height)
    collected_.clear();
  calibrator_.setIntrinsics(intrinsics);
}

CalibrationSession::Update CalibrationSession::addFrame(const CalibrationFrame& frame, double now_s,
                                                        CalibrationDebug* debug)
{
  Update update;
  if (phase_ == Phase::Collecting)
  {
    if (distinctPose(collected_, frame.joints, options_.min_pose_change_rad))
    {
      // The collect timeout counts from the first frame, so that a camera or robot that starts late still gets
      // the whole time to show its poses.
      if (collected_.empty())
        collect_start_s_ = now_s;
      collected_.push_back(frame);
      logMessage(LogLevel::Info, "collected frame " + std::to_string(collected_.size()) + " of " +
                                     std::to_string(options_.frames_per_calibration));
    }
    update.status = "collecting frames (" + std::to_string(collected_.size()) + " of " +
                    std::to_string(options_.frames_per_calibration) + ")";
    if (static_cast<int>(collected_.size()) >= options_.frames_per_calibration)
      return calibrateCollected(debug);
    return update;
  }
  if (phase_ != Phase::Tracking)
    return update;
  update.ran = true;
  update.result = tracker_.update(frame, debug);
  if (!tracker_.stateChange().empty())
    logMessage(LogLevel::Info, "tracker " + tracker_.stateChange());
  update.accepted = tracker_.accepted();
  const std::string state = trackerState();
  if (update.accepted)
  {
    T_base_cloud_ = tracker_.estimate();
    estimate_is_result_ = true;
    update.status = state;
  }
  else
    update.status = state + (tracker_.state() == Tracker::State::Tracking
                                 ? ""
                                 : " (last result rejected: " + update.result.reason + ")");
  return update;
}

CalibrationSession::Update CalibrationSession::tick(double now_s, CalibrationDebug* debug)
{
  if (phase_ != Phase::Collecting || collected_.empty() || now_s - collect_start_s_ <= options_.collect_timeout_s)
    return Update();
  char buf[160];
  std::snprintf(buf, sizeof(buf), "only %zu of %d frames at distinct robot poses after %.0f s; calibrating with them",
                collected_.size(), options_.frames_per_calibration, options_.collect_timeout_s);
  logMessage(LogLevel::Warn, buf);
  return calibrateCollected(debug);
}

CalibrationSession::Update CalibrationSession::calibrateCollected(CalibrationDebug* debug)
{
  Update update;
  update.ran = true;
  update.full_calibration = true;
  update.result = calibrator_.calibrate(collected_, T_base_cloud_, debug);
  if (calibrator_.settings().quality.suggest_next_pose)
    calibrator_.suggestNextPose(collected_, update.result);
  collected_.clear();
  const CalibrationResult& result = update.result;
  for (const auto& w : result.warnings)
    logMessage(LogLevel::Warn, w);
  for (const auto& line : correctionsText(result.corrections))
    logMessage(LogLevel::Info, line);
  if (result.next_pose.valid)
    logMessage(LogLevel::Info, nextPoseText(result.next_pose));
  if (result.converged)
  {
    logMessage(LogLevel::Info, "calibrated " + describe(result));
    if (options_.continuous)
      tracker_.resume(result.T_base_camera);
    T_base_cloud_ = result.T_base_camera;
    estimate_is_result_ = true;
    update.accepted = true;
    update.status = "calibrated";
    phase_ = options_.continuous ? Phase::Tracking : Phase::Done;
  }
  else
  {
    logMessage(LogLevel::Warn, "calibration rejected: " + result.reason +
                                   (options_.continuous ? "" : " (trying again with new frames)"));
    update.status = "calibration rejected: " + result.reason;
    // Once mode keeps trying; continuous mode goes back to tracking from the estimate in force.
    phase_ = options_.continuous ? Phase::Tracking : Phase::Collecting;
  }
  return update;
}

void CalibrationSession::startCollecting(double now_s)
{
  phase_ = Phase::Collecting;
  collected_.clear();
  collect_start_s_ = now_s;
}

void CalibrationSession::reset()
{
  collected_.clear();
  tracker_.reset(T_base_cloud_initial_);
  phase_ = options_.continuous ? Phase::Tracking : Phase::Done;
  T_base_cloud_ = T_base_cloud_initial_;
  estimate_is_result_ = false;
}

}  // namespace virtual_sensor_calibration
