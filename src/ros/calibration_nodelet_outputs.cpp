// What the calibration nodelet sends out: TF, the debug and robot-free clouds, the services' answers, the
// diagnostics and the result files. See calibration_nodelet.h.
#include "calibration_nodelet.h"

#include "virtual_sensor_calibration/result_io.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <pcl/common/transforms.h>

#include <limits>

namespace virtual_sensor_calibration
{
void CalibrationNodelet::publishTimer(const ros::TimerEvent&)
{
  if (session_options_.continuous)
    sendTransform(ros::Time::now());
}

void CalibrationNodelet::diagnosticsTimer(const ros::TimerEvent&)
{
  updater_->update();
}

void CalibrationNodelet::sendTransform(const ros::Time& stamp)
{
  geometry_msgs::TransformStamped t;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!have_estimate_ || child_frame_.empty())
      return;
    if (!estimate_is_result_ && !publish_initial_guess_)
      return;
    t = stampedTransform(T_base_cloud_ * T_camera_cloud_.inverse(), base_frame_, child_frame_, stamp);
  }
  if (tf_broadcaster_)
    tf_broadcaster_->sendTransform(t);
  else if (static_broadcaster_)
    static_broadcaster_->sendTransform(t);
}

void CalibrationNodelet::setProblem(const std::string& problem)
{
  std::lock_guard<std::mutex> lock(mutex_);
  problem_ = problem;
  problem_time_ = ros::WallTime::now();
}

void CalibrationNodelet::setStatus(const std::string& status)
{
  std::lock_guard<std::mutex> lock(mutex_);
  status_ = status;
}

// ---- Services ------------------------------------------------------------------------------------------

bool CalibrationNodelet::calibrateService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res)
{
  std::unique_lock<std::mutex> lock(mutex_);
  const std::uint64_t id = ++calibrate_requested_;
  wake_.notify_one();
  const auto limit = std::chrono::duration<double>(session_options_.collect_timeout_s + 120.0);
  if (!request_done_.wait_for(lock, limit, [&] { return stop_ || calibrate_done_ >= id; }))
  {
    res.success = false;
    res.message = "calibration did not finish in time";
    return true;
  }
  res.success = !stop_ && calibrate_success_;
  res.message = stop_ ? "shutting down" : calibrate_message_;
  return true;
}

bool CalibrationNodelet::resetService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res)
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    reset_requested_ = true;
  }
  wake_.notify_one();
  res.success = true;
  res.message = "estimate reset to the initial guess";
  return true;
}

bool CalibrationNodelet::saveService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res)
{
  res.success = saveResult(res.message);
  return true;
}

bool CalibrationNodelet::saveResult(std::string& message)
{
  ResultRecord record;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!have_good_result_)
    {
      message = "no accepted calibration to save yet";
      return false;
    }
    CalibrationResult result = last_good_result_;
    result.T_base_camera = T_base_cloud_;
    record = makeRecord(result, base_frame_, child_frame_, T_camera_cloud_.inverse());
  }
  try
  {
    writeResultFiles(record, result_file_, model_.get());
  }
  catch (const std::exception& e)
  {
    message = std::string("could not save: ") + e.what();
    ROS_ERROR_NAMED(kCalibrationLogger, "[%s] %s", getName().c_str(), message.c_str());
    return false;
  }
  message = "saved " + record.parent_frame + " -> " + record.child_frame + " to " + result_file_;
  ROS_INFO_NAMED(kCalibrationLogger, "[%s] %s", getName().c_str(), message.c_str());
  return true;
}

// ---- Diagnostics ---------------------------------------------------------------------------------------

void CalibrationNodelet::diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat)
{
  bool no_joints;
  std::size_t joint_messages;
  double joint_age = -1.0;
  {
    std::lock_guard<std::mutex> lock(joint_mutex_);
    no_joints = joints_.empty();
    joint_messages = joints_.messageCount();
    if (!no_joints)
      joint_age = (ros::WallTime::now() - last_joint_time_).toSec();
  }
  std::lock_guard<std::mutex> lock(mutex_);
  const bool recent_problem = !problem_.empty() && (ros::WallTime::now() - problem_time_).toSec() < 3.0;
  using diagnostic_msgs::DiagnosticStatus;
  if (no_joints)
    stat.summary(DiagnosticStatus::WARN, "no joint states received on " + joint_sub_.getTopic());
  else if (joint_age > 2.0)
    stat.summary(DiagnosticStatus::WARN, fmt("no joint states for %.1f s on %s", joint_age, joint_sub_.getTopic().c_str()));
  else if (clouds_received_ == 0)
    stat.summary(DiagnosticStatus::WARN, "no clouds received on " + cloud_sub_.getTopic());
  else if (!intrinsics_error_.empty())
    stat.summary(DiagnosticStatus::ERROR, "clouds not used: " + intrinsics_error_);
  else if (recent_problem)
    stat.summary(DiagnosticStatus::WARN, status_ + "; " + problem_);
  else if (!have_good_result_)
    stat.summary(DiagnosticStatus::WARN, status_);
  else if (last_good_result_.observability.weak)
    stat.summary(DiagnosticStatus::WARN, status_ + "; weakly observable: " + last_good_result_.observability.weak_direction);
  else
    stat.summary(DiagnosticStatus::OK, status_);

  stat.add("state", status_);
  stat.add("mode", session_options_.continuous ? "continuous" : "once");
  stat.add("tracker state", tracker_state_);
  stat.add("published transform", base_frame_ + " -> " + (child_frame_.empty() ? "(none yet)" : child_frame_));
  stat.add("estimate (cloud frame in base frame)", have_estimate_ ? describePose(T_base_cloud_) : "(none)");
  stat.add("estimate is calibrated", estimate_is_result_ ? "yes" : "no (initial guess)");
  stat.add("clouds received", clouds_received_);
  stat.add("clouds used", clouds_used_);
  stat.add("tracking updates", tracking_updates_);
  stat.add("cloud age after a tracking update, last / max (ms)",
           fmt("%.0f / %.0f", update_age_last_ms_, update_age_max_ms_));
  stat.add("joint state messages", joint_messages);
  stat.add("intrinsics", intrinsics_in_use_);
  stat.add("intrinsics source", intrinsics_source_);
  stat.add("camera_info topic", camera_info_topic_.empty() ? "(off)" : camera_info_sub_.getTopic());
  stat.add("camera_info messages", camera_info_received_);
  stat.add("last problem", problem_.empty() ? "(none)" : problem_);
  if (have_result_)
  {
    stat.add("last result", last_result_.converged ? "accepted" : "rejected: " + last_result_.reason);
    stat.add("last RMSE (mm)", fmt("%.2f", last_result_.rmse_m * 1e3));
    stat.add("last inlier ratio", fmt("%.3f", last_result_.inlier_ratio));
    stat.add("last time (ms)", fmt("%.1f", last_result_.ms.total));
    stat.add("last predicted 1-sigma", last_result_.uncertainty.valid
                                           ? fmt("%.2f mm at the camera centre", last_result_.uncertainty.translation_m * 1e3) +
                                                 fmt(", %.3f deg, %.2f mm at the robot",
                                                     last_result_.uncertainty.rotation_rad * kRadToDeg,
                                                     last_result_.uncertainty.displacement_m * 1e3)
                                           : std::string("(not predicted: unorganized cloud)"));
  }
  if (have_good_result_)
  {
    stat.add("good RMSE (mm)", fmt("%.2f", last_good_result_.rmse_m * 1e3));
    stat.add("good inlier ratio", fmt("%.3f", last_good_result_.inlier_ratio));
    stat.add("age of last good result (s)", fmt("%.1f", (ros::WallTime::now() - last_good_time_).toSec()));
    stat.add("observability", last_good_result_.observability.weak
                                  ? "weak: " + last_good_result_.observability.weak_direction
                                  : fmt("ok (eigenvalue ratio %.3g)", last_good_result_.observability.ratio));
  }
  else
    stat.add("age of last good result (s)", "never");
}

void CalibrationNodelet::finishRequest(bool success, const std::string& message)
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (calibrate_done_ >= calibrate_requested_)
      return;
    calibrate_done_ = calibrate_requested_;
    calibrate_success_ = success;
    calibrate_message_ = message;
  }
  request_done_.notify_all();
}

void CalibrationNodelet::accept(const CalibrationResult& result, const Eigen::Isometry3d& T_base_cloud)
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    T_base_cloud_ = T_base_cloud;
    have_estimate_ = true;
    estimate_is_result_ = true;
    last_good_result_ = result;
    have_good_result_ = true;
    last_good_time_ = ros::WallTime::now();
  }
  if (static_broadcaster_)
    sendTransform(ros::Time::now());
}

void CalibrationNodelet::publishDebug(const CalibrationDebug& debug, const Eigen::Isometry3d& T_base_cloud,
                                      const ros::Time& stamp)
{
  if (virtual_pub_.getNumSubscribers() > 0 && !debug.virtual_cloud_base.empty())
    virtual_pub_.publish(cloudToMsg(debug.virtual_cloud_base, base_frame_, stamp));
  if (aligned_pub_.getNumSubscribers() > 0 && !debug.cropped_camera.empty())
  {
    pcl::PointCloud<pcl::PointXYZ> aligned;
    pcl::transformPointCloud(debug.cropped_camera, aligned, T_base_cloud.matrix().cast<float>());
    aligned_pub_.publish(cloudToMsg(aligned, base_frame_, stamp));
  }
}

void CalibrationNodelet::publishRobotFree(const CalibrationFrame& frame, const std_msgs::Header& header)
{
  Eigen::Isometry3d T_base_cloud;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    T_base_cloud = T_base_cloud_;
  }
  const std::vector<int> robot =
      robotPointIndices(*model_, frame.joints, *frame.cloud, T_base_cloud, robot_free_distance_m_,
                        session_->calibrator().intrinsics());
  pcl::PointCloud<pcl::PointXYZ> out = *frame.cloud;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i : robot)
    out.points[static_cast<std::size_t>(i)].x = out.points[static_cast<std::size_t>(i)].y =
        out.points[static_cast<std::size_t>(i)].z = nan;
  robot_free_pub_.publish(cloudToMsg(out, header.frame_id, header.stamp));
}

}  // namespace virtual_sensor_calibration
