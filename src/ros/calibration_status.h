// What the calibration nodelet reports on /diagnostics (docs/REFERENCE.md, "Diagnostics"): its state, kept by the
// nodelet under its mutex, and the one function that turns it into a DiagnosticStatus.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"

#include <diagnostic_updater/DiagnosticStatusWrapper.h>
#include <Eigen/Geometry>
#include <ros/time.h>

#include <cstddef>
#include <string>

namespace virtual_sensor_calibration
{
struct CalibrationStatus
{
  std::string state = "waiting for clouds";
  std::string problem;  ///< the last thing that went wrong with an input
  ros::WallTime problem_time;
  std::string tracker_state = "uncalibrated";
  std::size_t clouds_received = 0, clouds_used = 0, tracking_updates = 0;
  /// Age of the cloud (now - its stamp) when a tracking update on it has finished: how far behind tracking runs.
  double update_age_last_ms = 0.0, update_age_max_ms = 0.0;
  bool have_estimate = false;       ///< something to publish (initial guess or an accepted result)
  bool estimate_is_result = false;
  Eigen::Isometry3d T_base_cloud = Eigen::Isometry3d::Identity();  ///< the estimate in force
  CalibrationResult last_result, last_good_result;
  bool have_result = false, have_good_result = false;
  ros::WallTime last_good_time;
  std::string intrinsics_in_use = "(no cloud yet)", intrinsics_source = "(no cloud yet)";
  std::string intrinsics_error;  ///< why the last cloud could not be used with any intrinsics

  void setProblem(const std::string& what)
  {
    problem = what;
    problem_time = ros::WallTime::now();
  }
  /// A result of the session; when accepted, `estimate` is in force.
  void recordResult(const CalibrationResult& result, bool accepted, const Eigen::Isometry3d& estimate,
                    const std::string& tracker);
  /// Back to the initial guess (in force when `have_initial`).
  void recordReset(const Eigen::Isometry3d& initial, bool have_initial, const std::string& tracker);
  /// A tracking update finished `age_ms` after its cloud's stamp.
  void recordTrackingUpdate(double age_ms);
};

/// What the nodelet knows beside its status: the topics, the frames and the joint states.
struct StatusContext
{
  bool continuous = true;
  std::string base_frame, child_frame;  ///< child_frame empty: nothing published yet
  std::string cloud_topic, joint_topic, camera_info_topic;  ///< camera_info_topic empty: not subscribed
  std::size_t camera_info_messages = 0;
  bool have_joints = false;
  double joint_age_s = -1.0;  ///< since the last joint state (wall time)
  std::size_t joint_messages = 0;
};

/// The summary (OK, WARN or ERROR with the reason that matters most) and every value of the status.
void reportCalibrationStatus(const CalibrationStatus& status, const StatusContext& context,
                             diagnostic_updater::DiagnosticStatusWrapper& stat);

/// The ~calibrate service's answer for a full calibration.
std::string describeCalibration(const CalibrationResult& result, bool accepted);

}  // namespace virtual_sensor_calibration
