#include "calibration_status.h"

#include "virtual_sensor_calibration/core/common.h"

#include <algorithm>
#include <cstdarg>
#include <cstdio>

namespace virtual_sensor_calibration
{
namespace
{
std::string fmt(const char* format, ...) __attribute__((format(printf, 1, 2)));

// printf-style formatting into a std::string.
std::string fmt(const char* format, ...)
{
  char buf[512];
  va_list args;
  va_start(args, format);
  std::vsnprintf(buf, sizeof(buf), format, args);
  va_end(args);
  return buf;
}

}  // namespace

std::string describeCalibration(const CalibrationResult& result, bool accepted)
{
  if (!accepted)
    return "calibration rejected: " + result.reason;
  return fmt("calibrated from %d frames: RMSE %.2f mm, inlier ratio %.2f; ", result.frame_count, result.rmse_m * 1e3,
             result.inlier_ratio) +
         describePose(result.T_base_camera);
}

void CalibrationStatus::recordResult(const CalibrationResult& result, bool accepted, const Eigen::Isometry3d& estimate,
                                     const std::string& tracker)
{
  last_result = result;
  have_result = true;
  tracker_state = tracker;
  if (!accepted)
    return;
  T_base_cloud = estimate;
  have_estimate = estimate_is_result = true;
  last_good_result = result;
  have_good_result = true;
  last_good_time = ros::WallTime::now();
}

void CalibrationStatus::recordReset(const Eigen::Isometry3d& initial, bool have_initial, const std::string& tracker)
{
  T_base_cloud = initial;
  have_estimate = have_initial;
  estimate_is_result = have_good_result = false;
  tracker_state = tracker;
  state = "reset to the initial guess";
}

void CalibrationStatus::recordTrackingUpdate(double age_ms)
{
  update_age_last_ms = age_ms;
  update_age_max_ms = std::max(update_age_max_ms, age_ms);
  ++tracking_updates;
}

void reportCalibrationStatus(const CalibrationStatus& s, const StatusContext& c,
                             diagnostic_updater::DiagnosticStatusWrapper& stat)
{
  const ros::WallTime now = ros::WallTime::now();
  const bool recent_problem = !s.problem.empty() && (now - s.problem_time).toSec() < 3.0;
  using diagnostic_msgs::DiagnosticStatus;
  if (!c.have_joints)
    stat.summary(DiagnosticStatus::WARN, "no joint states received on " + c.joint_topic);
  else if (c.joint_age_s > 2.0)
    stat.summary(DiagnosticStatus::WARN, fmt("no joint states for %.1f s on %s", c.joint_age_s, c.joint_topic.c_str()));
  else if (s.clouds_received == 0)
    stat.summary(DiagnosticStatus::WARN, "no clouds received on " + c.cloud_topic);
  else if (!s.intrinsics_error.empty())
    stat.summary(DiagnosticStatus::ERROR, "clouds not used: " + s.intrinsics_error);
  else if (recent_problem)
    stat.summary(DiagnosticStatus::WARN, s.state + "; " + s.problem);
  else if (!s.have_good_result)
    stat.summary(DiagnosticStatus::WARN, s.state);
  else if (s.last_good_result.observability.weak)
    stat.summary(DiagnosticStatus::WARN, s.state + "; weakly observable: " + s.last_good_result.observability.weak_direction);
  else
    stat.summary(DiagnosticStatus::OK, s.state);

  stat.add("state", s.state);
  stat.add("mode", c.continuous ? "continuous" : "once");
  stat.add("tracker state", s.tracker_state);
  stat.add("published transform", c.base_frame + " -> " + (c.child_frame.empty() ? "(none yet)" : c.child_frame));
  stat.add("estimate (cloud frame in base frame)", s.have_estimate ? describePose(s.T_base_cloud) : "(none)");
  stat.add("estimate is calibrated", s.estimate_is_result ? "yes" : "no (initial guess)");
  stat.add("clouds received", s.clouds_received);
  stat.add("clouds used", s.clouds_used);
  stat.add("tracking updates", s.tracking_updates);
  stat.add("cloud age after a tracking update, last / max (ms)",
           fmt("%.0f / %.0f", s.update_age_last_ms, s.update_age_max_ms));
  stat.add("joint state messages", c.joint_messages);
  stat.add("intrinsics", s.intrinsics_in_use);
  stat.add("intrinsics source", s.intrinsics_source);
  stat.add("camera_info topic", c.camera_info_topic.empty() ? "(off)" : c.camera_info_topic);
  stat.add("camera_info messages", c.camera_info_messages);
  stat.add("last problem", s.problem.empty() ? "(none)" : s.problem);
  if (s.have_result)
  {
    const CalibrationResult& r = s.last_result;
    stat.add("last result", r.converged ? "accepted" : "rejected: " + r.reason);
    stat.add("last RMSE (mm)", fmt("%.2f", r.rmse_m * 1e3));
    stat.add("last inlier ratio", fmt("%.3f", r.inlier_ratio));
    stat.add("last time (ms)", fmt("%.1f", r.ms.total));
    stat.add("last predicted 1-sigma",
             r.uncertainty.valid ? fmt("%.2f mm at the camera centre", r.uncertainty.translation_m * 1e3) +
                                       fmt(", %.3f deg, %.2f mm at the robot", r.uncertainty.rotation_rad * kRadToDeg,
                                           r.uncertainty.displacement_m * 1e3)
                                 : std::string("(not predicted: unorganized cloud)"));
  }
  if (s.have_good_result)
  {
    const CalibrationResult& g = s.last_good_result;
    stat.add("good RMSE (mm)", fmt("%.2f", g.rmse_m * 1e3));
    stat.add("good inlier ratio", fmt("%.3f", g.inlier_ratio));
    stat.add("age of last good result (s)", fmt("%.1f", (now - s.last_good_time).toSec()));
    stat.add("observability", g.observability.weak ? "weak: " + g.observability.weak_direction
                                                   : fmt("ok (eigenvalue ratio %.3g)", g.observability.ratio));
  }
  else
    stat.add("age of last good result (s)", "never");
}

}  // namespace virtual_sensor_calibration
