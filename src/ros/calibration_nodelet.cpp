// The calibration nodelet's way in: the callbacks that copy messages, and the worker that turns clouds into
// frames for the session. See calibration_nodelet.h.
#include "calibration_nodelet.h"

#include "virtual_sensor_calibration/frame_io.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <pluginlib/class_list_macros.hpp>

#include <chrono>
#include <cstdarg>
#include <cstdio>

namespace virtual_sensor_calibration
{
std::string fmt(const char* format, ...)
{
  char buf[512];
  va_list args;
  va_start(args, format);
  std::vsnprintf(buf, sizeof(buf), format, args);
  va_end(args);
  return buf;
}

namespace
{
const char* const kLogger = kCalibrationLogger;

double steadySeconds()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

// ---- Callbacks: copy and return --------------------------------------------------------------------------

void CalibrationNodelet::cloudCallback(const sensor_msgs::PointCloud2::ConstPtr& msg)
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    latest_cloud_ = msg;
    ++clouds_received_;
  }
  wake_.notify_one();
}

void CalibrationNodelet::jointCallback(const sensor_msgs::JointState::ConstPtr& msg)
{
  std::string error;
  bool ok;
  {
    std::lock_guard<std::mutex> lock(joint_mutex_);
    const double stamp = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
    ok = joints_.add(stamp, msg->name, msg->position, &error);
    if (ok)
      last_joint_time_ = ros::WallTime::now();
  }
  if (!ok)
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] joint state ignored: %s", getName().c_str(), error.c_str());
    setProblem("joint state ignored: " + error);
  }
}

void CalibrationNodelet::cameraInfoCallback(const sensor_msgs::CameraInfo::ConstPtr& msg)
{
  CameraIntrinsics K;
  try
  {
    K = intrinsicsFromCameraInfo(*msg, "camera_info on " + camera_info_sub_.getTopic());
  }
  catch (const InputError& e)
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] camera_info ignored: %s", getName().c_str(), e.what());
    setProblem(std::string("camera_info ignored: ") + e.what());
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  ++camera_info_received_;
  if (camera_info_version_ == 0 || !sameIntrinsics(K, latest_camera_info_))
  {
    latest_camera_info_ = K;
    ++camera_info_version_;
  }
}

// ---- Worker --------------------------------------------------------------------------------------------

void CalibrationNodelet::workerLoop()
{
  using Clock = std::chrono::steady_clock;
  Clock::time_point last_update = Clock::now() - std::chrono::hours(1);
  while (true)
  {
    sensor_msgs::PointCloud2::ConstPtr msg;
    bool reset = false, start_calibration = false;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait_for(lock, std::chrono::milliseconds(100), [&] {
        return stop_ || latest_cloud_ || reset_requested_ || calibrate_requested_ > calibrate_done_;
      });
      if (stop_)
        break;
      reset = reset_requested_;
      reset_requested_ = false;
      start_calibration = calibrate_requested_ > calibrate_done_ &&
                          session_->phase() != CalibrationSession::Phase::Collecting;
      msg = latest_cloud_;
      latest_cloud_.reset();
    }
    try
    {
      if (reset)
      {
        session_->reset();
        std::lock_guard<std::mutex> lock(mutex_);
        T_base_cloud_ = session_->estimate();
        have_estimate_ = have_initial_;
        estimate_is_result_ = false;
        have_good_result_ = false;
        tracker_state_ = session_->trackerState();
        status_ = "reset to the initial guess";
        ROS_INFO_NAMED(kLogger, "[%s] reset to the initial guess", getName().c_str());
      }
      if (reset && static_broadcaster_)
        sendTransform(ros::Time::now());
      if (start_calibration)
        session_->startCollecting(steadySeconds());
      // A collection that found too few distinct poses calibrates with what it has.
      CalibrationDebug debug;
      handle(session_->tick(steadySeconds(), &debug), debug);
      if (!msg)
        continue;
      const bool tracking = session_->phase() == CalibrationSession::Phase::Tracking;
      if (tracking)
      {
        const double period = 1.0 / max_update_rate_hz_;
        const double since = std::chrono::duration<double>(Clock::now() - last_update).count();
        if (since < period)
        {
          std::this_thread::sleep_for(std::chrono::duration<double>(period - since));
          std::lock_guard<std::mutex> lock(mutex_);  // a newer cloud may have come in meanwhile
          if (latest_cloud_)
          {
            msg = latest_cloud_;
            latest_cloud_.reset();
          }
        }
        last_update = Clock::now();
      }
      processCloud(msg);
      if (tracking && !msg->header.stamp.isZero())
      {
        const double age_ms = (ros::Time::now() - msg->header.stamp).toSec() * 1e3;
        std::lock_guard<std::mutex> lock(mutex_);
        update_age_last_ms_ = age_ms;
        update_age_max_ms_ = std::max(update_age_max_ms_, age_ms);
        ++tracking_updates_;
      }
    }
    catch (const std::exception& e)
    {
      ROS_ERROR_THROTTLE_NAMED(5.0, kLogger, "[%s] frame skipped: %s", getName().c_str(), e.what());
      setProblem(std::string("frame skipped: ") + e.what());
    }
  }
}

void CalibrationNodelet::handle(const CalibrationSession::Update& update, const CalibrationDebug& debug)
{
  const bool once = !session_options_.continuous;
  if (!update.status.empty())
    setStatus(update.status + (once && update.accepted ? " (static transform published)" : ""));
  if (!update.ran)
    return;
  const CalibrationResult& result = update.result;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_result_ = result;
    have_result_ = true;
    tracker_state_ = session_->trackerState();
  }
  if (update.accepted)
    accept(result, session_->estimate());
  if (update.full_calibration)
  {
    if (update.accepted)
      finishRequest(true, fmt("calibrated from %d frames: RMSE %.2f mm, inlier ratio %.2f; ", result.frame_count,
                              result.rmse_m * 1e3, result.inlier_ratio) +
                              describePose(result.T_base_camera));
    else
      finishRequest(false, "calibration rejected: " + result.reason);
    std::string message;
    if (update.accepted && save_on_success_)
      saveResult(message);
  }
  publishDebug(debug, result.T_base_camera, ros::Time::now());
}

void CalibrationNodelet::processCloud(const sensor_msgs::PointCloud2::ConstPtr& msg)
{
  const std::string& frame = msg->header.frame_id;
  if (frame.empty())
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud ignored: no frame_id", getName().c_str());
    setProblem("cloud ignored: no frame_id");
    return;
  }
  if (!frames_resolved_)
  {
    const std::string expected = cloud_frame_param_.empty() ? frame : cloud_frame_param_;
    if (frame != expected)
    {
      ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud ignored: frame '%s', ~cloud_frame is '%s'", getName().c_str(),
                              frame.c_str(), expected.c_str());
      setProblem("cloud in frame '" + frame + "', expected '" + expected + "'");
      return;
    }
    setStatus("waiting for TF");
    if (!resolveFrames(frame))
      return;
    setStatus(session_->phase() == CalibrationSession::Phase::Collecting ? "collecting frames" : "waiting for a usable frame");
  }
  else if (frame != cloud_frame_)
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud ignored: frame '%s', expected '%s'", getName().c_str(),
                            frame.c_str(), cloud_frame_.c_str());
    setProblem("cloud in frame '" + frame + "', expected '" + cloud_frame_ + "'");
    return;
  }

  const bool want_robot_free = robot_free_pub_.getNumSubscribers() > 0;
  if (!session_->wantsFrames() && !want_robot_free)
    return;

  const double stamp = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
  CalibrationFrame frame_data;
  std::string problem;
  bool usable;
  {
    std::lock_guard<std::mutex> lock(joint_mutex_);
    usable = frameJointsAt(joints_, model_->activeJointNames(), stamp, session_options_, frame_data, problem);
  }
  if (!usable)
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud ignored: %s", getName().c_str(), problem.c_str());
    setProblem(problem);
    return;
  }
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;
  try
  {
    cloud = cloudFromMsg(*msg);
  }
  catch (const InputError& e)
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud ignored: %s", getName().c_str(), e.what());
    setProblem(std::string("cloud ignored: ") + e.what());
    return;
  }
  // Infinite and huge coordinates become NaN here, before any search can see them.
  const ScreenedCloud screened = screenCloud(cloud);
  if (screened.usable < static_cast<std::size_t>(settings_.quality.min_points))
  {
    const std::string problem = fmt("cloud ignored: only %zu valid points (the others are %s, or it is empty)",
                                    screened.usable, unusablePointsText().c_str());
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
    setProblem(problem);
    return;
  }
  if (!applyIntrinsics(*screened.cloud))
    return;
  frame_data.cloud = screened.cloud;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++clouds_used_;
    if ((ros::WallTime::now() - problem_time_).toSec() > 1.0)
      problem_.clear();
  }
  if (screened.replaced > 0)
  {
    const std::string problem = "cloud used without " + replacedPointsText(screened.replaced);
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
    setProblem(problem);
  }
  if (want_robot_free)
    publishRobotFree(frame_data, msg->header);
  if (!session_->wantsFrames())
    return;
  const bool collecting = session_->phase() == CalibrationSession::Phase::Collecting;
  CalibrationDebug debug;
  const bool want_debug = collecting || virtual_pub_.getNumSubscribers() > 0 || aligned_pub_.getNumSubscribers() > 0;
  handle(session_->addFrame(frame_data, steadySeconds(), want_debug ? &debug : nullptr), debug);
}

bool CalibrationNodelet::applyIntrinsics(const pcl::PointCloud<pcl::PointXYZ>& cloud)
{
  std::uint64_t version;
  CameraIntrinsics camera_info;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    version = camera_info_version_;
    camera_info = latest_camera_info_;
  }
  ResolvedIntrinsics resolved;
  try
  {
    if (version != camera_info_applied_)
    {
      intrinsics_resolver_.setCameraInfo(camera_info, "camera_info on " + camera_info_sub_.getTopic());
      camera_info_applied_ = version;
    }
    resolved = intrinsics_resolver_.resolve(cloud, "cloud on " + cloud_sub_.getTopic());
  }
  catch (const InputError& e)
  {
    ROS_ERROR_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud not used: %s", getName().c_str(), e.what());
    setProblem(std::string("cloud not used: ") + e.what());
    std::lock_guard<std::mutex> lock(mutex_);
    intrinsics_error_ = e.what();
    return false;
  }
  const CameraIntrinsics& K = resolved.intrinsics;
  session_->setIntrinsics(K);
  const std::string summary = resolved.summary();
  if (summary != intrinsics_logged_)
  {
    ROS_INFO_NAMED(kLogger, "[%s] intrinsics in use: %s%s", getName().c_str(), summary.c_str(),
                   resolved.source == IntrinsicsSource::FittedFromCloud && !camera_info_topic_.empty()
                       ? (" (no camera_info on " + camera_info_sub_.getTopic() + " yet)").c_str()
                       : "");
    intrinsics_logged_ = summary;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  intrinsics_in_use_ = summary;
  intrinsics_source_ = intrinsicsSourceName(resolved.source);
  intrinsics_error_.clear();
  return true;
}

}  // namespace virtual_sensor_calibration

PLUGINLIB_EXPORT_CLASS(virtual_sensor_calibration::CalibrationNodelet, nodelet::Nodelet)
