// The calibration nodelet: wiring between ROS and the core Calibrator / Tracker.
//
// Frames (see the README):
//   base_frame   the robot model's base (the URDF root unless ~base_frame names another link)
//   cloud frame  the clouds' header frame (an optical frame, for example kinect2_ir_optical_frame);
//                the core estimates T_base_cloud
//   camera_frame the root of the camera's own TF tree (kinect2_link). The nodelet publishes
//                base_frame -> camera_frame, computed as T_base_camera = T_base_cloud * T_camera_cloud^-1,
//                where T_camera_cloud comes from TF (the driver's or a URDF's static transforms).
// When camera_frame is empty or equal to the cloud frame, or TF never offers camera_frame -> cloud frame
// (waited for ~camera_tf_timeout), base_frame -> cloud frame is published instead, with a warning.
//
// Intrinsics (IntrinsicsResolver): the latest message on ~camera_info_topic, else the ~image_width ... ~cy
// parameters when any is set, else fitted from the organized cloud, else the Kinect V2 defaults. A size that
// disagrees with the cloud's is reported (diagnostics ERROR) and the cloud is not used.
//
// Threads: subscriber, timer and diagnostics callbacks run on the nodelet's single-threaded queue and
// only copy data under a mutex. The services run on the multi-threaded queue (~calibrate waits for its
// result). One worker thread does everything heavy, always on the newest cloud.

#include "virtual_sensor_calibration/calibrator.h"
#include "virtual_sensor_calibration/camera_info.h"
#include "virtual_sensor_calibration/frame_io.h"
#include "virtual_sensor_calibration/result_io.h"
#include "virtual_sensor_calibration/robot_model.h"
#include "virtual_sensor_calibration/ros/joint_state_buffer.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"
#include "virtual_sensor_calibration/tracker.h"

#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <pcl/common/transforms.h>
#include <pcl/console/print.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/names.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <mutex>
#include <thread>

namespace virtual_sensor_calibration
{
namespace
{
const char* kLogger = "calibration";

std::string fmt(const char* format, ...) __attribute__((format(printf, 1, 2)));
std::string fmt(const char* format, ...)
{
  char buf[512];
  va_list args;
  va_start(args, format);
  std::vsnprintf(buf, sizeof(buf), format, args);
  va_end(args);
  return buf;
}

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

std::string expandHome(const std::string& path)
{
  if (path.size() >= 2 && path[0] == '~' && path[1] == '/')
  {
    const char* home = std::getenv("HOME");
    return std::string(home ? home : "") + path.substr(1);
  }
  return path;
}
}  // namespace

class CalibrationNodelet : public nodelet::Nodelet
{
public:
  CalibrationNodelet() = default;
  ~CalibrationNodelet() override;

private:
  enum class Mode
  {
    Once,
    Continuous
  };
  enum class Phase
  {
    Collecting,  ///< gathering frames_per_calibration frames for a full calibration
    Tracking,    ///< continuous mode: every usable frame goes to the Tracker
    Done         ///< once mode: calibrated; frames only feed ~robot_free_cloud
  };

  void onInit() override;
  void readParameters();
  void loadModel();

  void cloudCallback(const sensor_msgs::PointCloud2::ConstPtr& msg);
  void jointCallback(const sensor_msgs::JointState::ConstPtr& msg);
  void cameraInfoCallback(const sensor_msgs::CameraInfo::ConstPtr& msg);
  void publishTimer(const ros::TimerEvent&);
  void diagnosticsTimer(const ros::TimerEvent&);
  bool calibrateService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool resetService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool saveService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat);

  void workerLoop();
  void processCloud(const sensor_msgs::PointCloud2::ConstPtr& msg);
  bool resolveFrames(const std::string& cloud_frame);
  bool applyIntrinsics(const pcl::PointCloud<pcl::PointXYZ>& cloud);
  void runCalibration();
  void finishRequest(bool success, const std::string& message);
  void accept(const CalibrationResult& result, const Eigen::Isometry3d& T_base_cloud, const std::string& how);
  void publishDebug(const CalibrationDebug& debug, const Eigen::Isometry3d& T_base_cloud, const ros::Time& stamp);
  void publishRobotFree(const CalibrationFrame& frame, const std_msgs::Header& header);
  void sendTransform(const ros::Time& stamp);
  void setProblem(const std::string& problem);
  void setStatus(const std::string& status);
  bool saveResult(std::string& message);

  // ---- Configuration (set in onInit, read-only afterwards) ----
  std::string robot_description_param_, base_frame_, camera_frame_, cloud_frame_param_, initial_frame_, result_file_;
  Mode mode_ = Mode::Continuous;
  double rate_hz_ = 10.0, max_update_rate_hz_ = 2.0, max_joint_velocity_ = 0.05, velocity_window_s_ = 0.2;
  double collect_timeout_s_ = 20.0, min_pose_change_rad_ = 0.05, camera_tf_timeout_s_ = 2.0;
  double robot_free_distance_m_ = 0.03, joint_hold_s_ = 0.25;
  int frames_per_calibration_ = 1;
  bool publish_initial_guess_ = true, calibrate_on_start_ = true, save_on_success_ = false;
  bool have_initial_pose_ = false;
  Eigen::Isometry3d T_base_cloud_initial_param_ = Eigen::Isometry3d::Identity();
  CalibrationSettings settings_;
  std::string camera_info_topic_;  ///< empty: no subscription
  CameraIntrinsics nominal_intrinsics_;  ///< ~image_width ... ~cy, or the Kinect V2 defaults
  bool have_nominal_intrinsics_ = false;  ///< any of those parameters is set
  std::shared_ptr<RobotModel> model_;

  // ---- ROS interfaces ----
  ros::Subscriber cloud_sub_, joint_sub_, camera_info_sub_;
  ros::Publisher virtual_pub_, aligned_pub_, robot_free_pub_;
  ros::ServiceServer calibrate_srv_, reset_srv_, save_srv_;
  ros::Timer publish_timer_, diagnostics_timer_;
  std::unique_ptr<diagnostic_updater::Updater> updater_;
  std::unique_ptr<tf2_ros::Buffer> tf_buffer_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> tf_broadcaster_;
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> static_broadcaster_;

  // ---- Worker-only state ----
  std::unique_ptr<Calibrator> calibrator_;
  std::unique_ptr<Tracker> tracker_;
  IntrinsicsResolver intrinsics_resolver_;
  std::uint64_t camera_info_applied_ = 0;  ///< camera_info_version_ given to the resolver
  std::string intrinsics_logged_;
  Phase phase_ = Phase::Collecting;
  std::vector<CalibrationFrame> collected_;
  std::chrono::steady_clock::time_point collect_start_;
  bool frames_resolved_ = false;
  std::chrono::steady_clock::time_point first_cloud_time_;
  bool seen_cloud_ = false;

  // ---- Shared state (mutex_) ----
  std::mutex mutex_;
  std::condition_variable wake_, request_done_;
  bool stop_ = false;
  sensor_msgs::PointCloud2::ConstPtr latest_cloud_;
  std::size_t clouds_received_ = 0, clouds_used_ = 0;
  // Age of the cloud (now - its stamp) when a tracking update on it has finished: how far behind tracking runs.
  double update_age_last_ms_ = 0.0, update_age_max_ms_ = 0.0;
  std::size_t tracking_updates_ = 0;
  bool reset_requested_ = false;
  std::uint64_t calibrate_requested_ = 0, calibrate_done_ = 0;
  bool calibrate_success_ = false;
  std::string calibrate_message_;
  std::string cloud_frame_;       ///< the clouds' frame, fixed by ~cloud_frame or the first cloud
  std::string child_frame_;       ///< the frame whose parent transform is published
  Eigen::Isometry3d T_camera_cloud_ = Eigen::Isometry3d::Identity();
  bool have_estimate_ = false;    ///< something to publish (initial guess or an accepted result)
  bool estimate_is_result_ = false;
  Eigen::Isometry3d T_base_cloud_ = Eigen::Isometry3d::Identity();  ///< the estimate in force
  Eigen::Isometry3d T_base_cloud_initial_ = Eigen::Isometry3d::Identity();
  bool have_initial_ = false;
  CalibrationResult last_result_, last_good_result_;
  bool have_result_ = false, have_good_result_ = false;
  ros::WallTime last_good_time_;
  std::string status_ = "waiting for clouds", problem_;
  ros::WallTime problem_time_;
  std::string tracker_state_ = "uncalibrated";
  CameraIntrinsics latest_camera_info_;
  std::uint64_t camera_info_version_ = 0;  ///< counts changes of latest_camera_info_
  std::size_t camera_info_received_ = 0;
  std::string intrinsics_in_use_ = "(no cloud yet)", intrinsics_source_ = "(no cloud yet)";
  std::string intrinsics_error_;  ///< why the last cloud could not be used with any intrinsics

  std::mutex joint_mutex_;
  JointStateBuffer joints_{5.0, 0.25};
  ros::WallTime last_joint_time_;

  std::thread worker_;
};

CalibrationNodelet::~CalibrationNodelet()
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  request_done_.notify_all();
  if (worker_.joinable())
    worker_.join();
}

void CalibrationNodelet::onInit()
{
  installRosLogSink();
  // PCL prints its own notes (for example RANSAC finding no plane) to stderr; the nodelet reports for itself.
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  try
  {
    readParameters();
    loadModel();
    calibrator_.reset(new Calibrator(model_, settings_, nominal_intrinsics_));
    if (have_nominal_intrinsics_)
      intrinsics_resolver_.setNominal(nominal_intrinsics_, "the ~image_width ... ~cy parameters");
  }
  catch (const std::exception& e)
  {
    ROS_FATAL_NAMED(kLogger, "[%s] not started: %s", getName().c_str(), e.what());
    throw;  // the nodelet loader reports the failure and unloads this nodelet
  }

  ros::NodeHandle& nh = getNodeHandle();
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  tf_buffer_.reset(new tf2_ros::Buffer(ros::Duration(30.0)));
  tf_listener_.reset(new tf2_ros::TransformListener(*tf_buffer_, nh));
  if (mode_ == Mode::Continuous)
    tf_broadcaster_.reset(new tf2_ros::TransformBroadcaster);
  else
    static_broadcaster_.reset(new tf2_ros::StaticTransformBroadcaster);

  T_base_cloud_initial_ = T_base_cloud_initial_param_;
  have_initial_ = have_initial_pose_ && initial_frame_.empty();
  tracker_.reset(new Tracker(*calibrator_, T_base_cloud_initial_));
  phase_ = mode_ == Mode::Continuous ? Phase::Tracking : (calibrate_on_start_ ? Phase::Collecting : Phase::Done);
  collect_start_ = std::chrono::steady_clock::now();

  virtual_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("virtual_cloud", 1);
  aligned_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("aligned_cloud", 1);
  robot_free_pub_ = pnh.advertise<sensor_msgs::PointCloud2>("robot_free_cloud", 1);

  updater_.reset(new diagnostic_updater::Updater(nh, pnh, getName()));
  updater_->setHardwareID(camera_frame_.empty() ? "camera" : camera_frame_);
  updater_->add("calibration", this, &CalibrationNodelet::diagnose);

  ros::NodeHandle& mt_pnh = getMTPrivateNodeHandle();
  calibrate_srv_ = mt_pnh.advertiseService("calibrate", &CalibrationNodelet::calibrateService, this);
  reset_srv_ = mt_pnh.advertiseService("reset", &CalibrationNodelet::resetService, this);
  save_srv_ = mt_pnh.advertiseService("save", &CalibrationNodelet::saveService, this);

  worker_ = std::thread(&CalibrationNodelet::workerLoop, this);

  publish_timer_ = nh.createTimer(ros::Duration(1.0 / rate_hz_), &CalibrationNodelet::publishTimer, this);
  diagnostics_timer_ = nh.createTimer(ros::Duration(0.5), &CalibrationNodelet::diagnosticsTimer, this);
  cloud_sub_ = nh.subscribe("points", 2, &CalibrationNodelet::cloudCallback, this);
  joint_sub_ = nh.subscribe("joint_states", 200, &CalibrationNodelet::jointCallback, this);
  if (!camera_info_topic_.empty())
    camera_info_sub_ = nh.subscribe(camera_info_topic_, 1, &CalibrationNodelet::cameraInfoCallback, this);

  ROS_INFO_NAMED(kLogger, "[%s] %s mode: calibrating %s from %s; publishing %s -> %s", getName().c_str(),
                 mode_ == Mode::Once ? "once" : "continuous", cloud_sub_.getTopic().c_str(),
                 joint_sub_.getTopic().c_str(), base_frame_.c_str(),
                 camera_frame_.empty() ? "(the cloud frame)" : camera_frame_.c_str());
  std::string intrinsics_plan =
      have_nominal_intrinsics_
          ? "the ~image_width ... ~cy parameters (" + describeIntrinsics(nominal_intrinsics_) + ")"
          : "fitted from the organized cloud";
  if (!camera_info_topic_.empty())
    intrinsics_plan = "camera_info on " + camera_info_sub_.getTopic() + " once it comes, until then " + intrinsics_plan;
  ROS_INFO_NAMED(kLogger, "[%s] intrinsics: %s", getName().c_str(), intrinsics_plan.c_str());
}

void CalibrationNodelet::readParameters()
{
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  const std::string L = kLogger;
  ROS_INFO_NAMED(kLogger, "[%s] parameters in force:", getName().c_str());
  robot_description_param_ = readStringParam(pnh, "robot_description", "robot_description", L);
  base_frame_ = readStringParam(pnh, "base_frame", "", L);
  camera_frame_ = readStringParam(pnh, "camera_frame", "kinect2_link", L);
  cloud_frame_param_ = readStringParam(pnh, "cloud_frame", "", L);
  initial_frame_ = readStringParam(pnh, "initial_frame", "", L);
  have_initial_pose_ = readPoseParam(pnh, "initial_pose", T_base_cloud_initial_param_);
  if (have_initial_pose_)
    ROS_INFO_NAMED(kLogger, "initial_pose = %s (pose of the cloud frame in the base frame)",
                   describePose(T_base_cloud_initial_param_).c_str());
  if (have_initial_pose_ && !initial_frame_.empty())
    throw InputError("set either ~initial_pose or ~initial_frame, not both");
  if (!have_initial_pose_ && initial_frame_.empty())
    throw InputError("no initial guess: set ~initial_pose (\"x y z roll pitch yaw\" of the cloud frame in the base "
                     "frame, m and rad) or ~initial_frame (a TF frame at the guessed pose of ~camera_frame)");
  mode_ = readStringParam(pnh, "mode", "continuous", L, {"once", "continuous"}) == "once" ? Mode::Once
                                                                                         : Mode::Continuous;
  rate_hz_ = readDoubleParam(pnh, "rate", 10.0, 0.1, 1000.0, "Hz (TF broadcast in continuous mode)", L);
  max_update_rate_hz_ = readDoubleParam(pnh, "max_update_rate", 2.0, 0.01, 100.0, "Hz (tracking updates)", L);
  max_joint_velocity_ = readDoubleParam(pnh, "max_joint_velocity", 0.05, 0.0, 100.0, "rad/s", L);
  velocity_window_s_ = readDoubleParam(pnh, "joint_velocity_window", 0.2, 0.0, 2.0, "s (either side of a stamp)", L);
  joint_hold_s_ = readDoubleParam(pnh, "joint_state_tolerance", 0.25, 0.0, 5.0, "s", L);
  frames_per_calibration_ = readIntParam(pnh, "frames_per_calibration", 1, 1, 50, "frames", L);
  min_pose_change_rad_ = readDoubleParam(pnh, "min_pose_change", 0.05, 0.0, 10.0, "rad (between collected frames)", L);
  collect_timeout_s_ = readDoubleParam(pnh, "collect_timeout", 20.0, 0.0, 3600.0, "s", L);
  camera_tf_timeout_s_ = readDoubleParam(pnh, "camera_tf_timeout", 2.0, 0.0, 60.0, "s", L);
  robot_free_distance_m_ = readDoubleParam(pnh, "robot_free_distance", 0.03, 0.001, 1.0, "m", L);
  publish_initial_guess_ = readBoolParam(pnh, "publish_initial_guess", true, L);
  calibrate_on_start_ = readBoolParam(pnh, "calibrate_on_start", true, L);
  save_on_success_ = readBoolParam(pnh, "save_on_success", false, L);
  const std::string default_result =
      "~/.ros/virtual_sensor_calibration_" + (camera_frame_.empty() ? std::string("camera") : camera_frame_) + ".yaml";
  result_file_ = expandHome(readStringParam(pnh, "result_file", default_result, L));
  // Beside the cloud: kinect2_bridge publishes /kinect2/sd/camera_info next to /kinect2/sd/points.
  const std::string cloud_topic = getNodeHandle().resolveName("points");
  camera_info_topic_ = readStringParam(
      pnh, "camera_info_topic", ros::names::append(ros::names::parentNamespace(cloud_topic), "camera_info"), L);
  for (const char* name : {"image_width", "image_height", "fx", "fy", "cx", "cy"})
    have_nominal_intrinsics_ = have_nominal_intrinsics_ || pnh.hasParam(name);
  if (have_nominal_intrinsics_)
  {
    CameraIntrinsics& K = nominal_intrinsics_;
    K.width = readIntParam(pnh, "image_width", K.width, 1, 20000, "px", L);
    K.height = readIntParam(pnh, "image_height", K.height, 1, 20000, "px", L);
    K.fx = readDoubleParam(pnh, "fx", K.fx, 1.0, 1e5, "px", L);
    K.fy = readDoubleParam(pnh, "fy", K.fy, 1.0, 1e5, "px", L);
    K.cx = readDoubleParam(pnh, "cx", K.cx, -1e5, 1e5, "px", L);
    K.cy = readDoubleParam(pnh, "cy", K.cy, -1e5, 1e5, "px", L);
  }
  else
    ROS_INFO_NAMED(kLogger, "image_width, image_height, fx, fy, cx, cy: not set (the intrinsics come from camera_info "
                            "or are fitted from the organized cloud)");
  readCoreParameters(pnh, settings_, L);
  joints_ = JointStateBuffer(5.0, joint_hold_s_);
  warnUnknownParams(pnh,
                    {"robot_description", "base_frame", "camera_frame", "cloud_frame", "initial_frame", "initial_pose",
                     "mode", "rate", "max_update_rate", "max_joint_velocity", "joint_velocity_window",
                     "joint_state_tolerance", "frames_per_calibration", "min_pose_change", "collect_timeout",
                     "camera_tf_timeout", "robot_free_distance", "publish_initial_guess", "calibrate_on_start",
                     "save_on_success", "result_file", "camera_info_topic", "image_width", "image_height", "fx", "fy",
                     "cx", "cy", "diagnostic_period"},
                    L);
}

void CalibrationNodelet::loadModel()
{
  ros::NodeHandle& nh = getNodeHandle();
  std::string key;
  model_ = loadRobotModelParam(nh, robot_description_param_, base_frame_, &key);
  base_frame_ = model_->baseFrame();
  ROS_INFO_NAMED(kLogger, "[%s] robot '%s' from %s: %zu links, %zu triangles, base frame %s", getName().c_str(),
                 model_->name().c_str(), key.c_str(), model_->linkNames().size(), model_->triangleCount(),
                 base_frame_.c_str());
}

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

void CalibrationNodelet::publishTimer(const ros::TimerEvent&)
{
  if (mode_ == Mode::Continuous)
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
  const auto limit = std::chrono::duration<double>(collect_timeout_s_ + 120.0);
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
    writeResultFiles(record, result_file_);
  }
  catch (const std::exception& e)
  {
    message = std::string("could not save: ") + e.what();
    ROS_ERROR_NAMED(kLogger, "[%s] %s", getName().c_str(), message.c_str());
    return false;
  }
  message = "saved " + record.parent_frame + " -> " + record.child_frame + " to " + result_file_;
  ROS_INFO_NAMED(kLogger, "[%s] %s", getName().c_str(), message.c_str());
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
  stat.add("mode", mode_ == Mode::Once ? "once" : "continuous");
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
      start_calibration = calibrate_requested_ > calibrate_done_ && phase_ != Phase::Collecting;
      msg = latest_cloud_;
      latest_cloud_.reset();
    }
    try
    {
      if (reset)
      {
        collected_.clear();
        tracker_->reset(T_base_cloud_initial_);
        phase_ = mode_ == Mode::Continuous ? Phase::Tracking : Phase::Done;
        std::lock_guard<std::mutex> lock(mutex_);
        T_base_cloud_ = T_base_cloud_initial_;
        have_estimate_ = have_initial_;
        estimate_is_result_ = false;
        have_good_result_ = false;
        tracker_state_ = Tracker::stateName(tracker_->state());
        status_ = "reset to the initial guess";
        ROS_INFO_NAMED(kLogger, "[%s] reset to the initial guess", getName().c_str());
      }
      if (reset && static_broadcaster_)
        sendTransform(ros::Time::now());
      if (start_calibration)
      {
        phase_ = Phase::Collecting;
        collected_.clear();
        collect_start_ = Clock::now();
      }
      // A collection that found too few distinct poses calibrates with what it has.
      if (phase_ == Phase::Collecting && !collected_.empty() &&
          std::chrono::duration<double>(Clock::now() - collect_start_).count() > collect_timeout_s_)
      {
        ROS_WARN_NAMED(kLogger, "[%s] only %zu of %d frames at distinct robot poses after %.0f s; calibrating with them",
                       getName().c_str(), collected_.size(), frames_per_calibration_, collect_timeout_s_);
        runCalibration();
      }
      if (!msg)
        continue;
      if (phase_ == Phase::Tracking)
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
      const bool tracking = phase_ == Phase::Tracking;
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

bool CalibrationNodelet::resolveFrames(const std::string& cloud_frame)
{
  // The camera's internal chain camera_frame -> cloud frame, decided once.
  Eigen::Isometry3d T_camera_cloud = Eigen::Isometry3d::Identity();
  std::string child = cloud_frame;
  if (!camera_frame_.empty() && camera_frame_ != cloud_frame)
  {
    std::string error;
    if (tf_buffer_->canTransform(camera_frame_, cloud_frame, ros::Time(0), ros::Duration(camera_tf_timeout_s_), &error))
    {
      T_camera_cloud = eigenFromTransform(tf_buffer_->lookupTransform(camera_frame_, cloud_frame, ros::Time(0)).transform);
      child = camera_frame_;
      ROS_INFO_NAMED(kLogger, "[%s] %s -> %s from TF: %s", getName().c_str(), camera_frame_.c_str(),
                     cloud_frame.c_str(), describePose(T_camera_cloud).c_str());
    }
    else if (!initial_frame_.empty())
    {
      // The guess is the pose of camera_frame; without the camera's own chain it cannot be turned into the
      // pose of the cloud's frame, and taking it as that would be silently off by the optical rotation.
      const std::string problem = "no TF " + camera_frame_ + " -> " + cloud_frame +
                                  ": ~initial_frame gives the pose of ~camera_frame, which needs the camera's own "
                                  "frames (kinect2_bridge publish_tf:=true), or give ~initial_pose of the cloud frame";
      ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
      setProblem(problem);
      return false;
    }
    else
      ROS_WARN_NAMED(kLogger,
                     "[%s] no TF %s -> %s after %.1f s (is the camera driver publishing its frames?): publishing %s -> %s "
                     "directly instead of %s -> %s",
                     getName().c_str(), camera_frame_.c_str(), cloud_frame.c_str(), camera_tf_timeout_s_,
                     base_frame_.c_str(), cloud_frame.c_str(), base_frame_.c_str(), camera_frame_.c_str());
  }
  Eigen::Isometry3d T_base_cloud_initial = T_base_cloud_initial_param_;
  if (!initial_frame_.empty())
  {
    std::string error;
    if (!tf_buffer_->canTransform(base_frame_, initial_frame_, ros::Time(0), ros::Duration(camera_tf_timeout_s_), &error))
    {
      const std::string problem = "waiting for TF " + base_frame_ + " -> " + initial_frame_ + " (~initial_frame)";
      ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
      setProblem(problem);
      return false;
    }
    const Eigen::Isometry3d T_base_initial =
        eigenFromTransform(tf_buffer_->lookupTransform(base_frame_, initial_frame_, ros::Time(0)).transform);
    T_base_cloud_initial = T_base_initial * T_camera_cloud;
    ROS_INFO_NAMED(kLogger, "[%s] initial guess from TF frame %s: %s", getName().c_str(), initial_frame_.c_str(),
                   describePose(T_base_initial).c_str());
  }
  ROS_INFO_NAMED(kLogger, "[%s] initial guess of %s in %s: %s", getName().c_str(), cloud_frame.c_str(),
                 base_frame_.c_str(), describePose(T_base_cloud_initial).c_str());
  {
    std::lock_guard<std::mutex> lock(mutex_);
    cloud_frame_ = cloud_frame;
    child_frame_ = child;
    T_camera_cloud_ = T_camera_cloud;
    T_base_cloud_initial_ = T_base_cloud_initial;
    T_base_cloud_ = T_base_cloud_initial;
    have_initial_ = true;
    have_estimate_ = true;
  }
  tracker_->reset(T_base_cloud_initial);
  if (static_broadcaster_)
    sendTransform(ros::Time::now());
  frames_resolved_ = true;
  return true;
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
    setStatus(phase_ == Phase::Collecting ? "collecting frames" : "waiting for a usable frame");
  }
  else if (frame != cloud_frame_)
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud ignored: frame '%s', expected '%s'", getName().c_str(),
                            frame.c_str(), cloud_frame_.c_str());
    setProblem("cloud in frame '" + frame + "', expected '" + cloud_frame_ + "'");
    return;
  }

  const bool want_robot_free = robot_free_pub_.getNumSubscribers() > 0;
  if (phase_ == Phase::Done && !want_robot_free)
    return;

  const double stamp = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
  CalibrationFrame frame_data;
  std::string error, fastest;
  double velocity = 0.0;
  bool have_joints;
  {
    std::lock_guard<std::mutex> lock(joint_mutex_);
    have_joints = joints_.lookup(stamp, frame_data.joints, model_->activeJointNames(), &error);
    if (have_joints)
      velocity = joints_.maxVelocity(stamp - velocity_window_s_, stamp + velocity_window_s_, &fastest);
  }
  if (!have_joints)
  {
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] cloud ignored: %s", getName().c_str(), error.c_str());
    setProblem(error);
    return;
  }
  if (velocity > max_joint_velocity_)
  {
    const std::string problem =
        fmt("robot moving (%s at %.3f rad/s, ~max_joint_velocity %.3f): frame not used", fastest.c_str(), velocity,
            max_joint_velocity_);
    ROS_INFO_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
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
    const std::string problem =
        fmt("cloud ignored: only %zu valid points (the others are NaN, infinite or beyond %.0f m, or it is empty)",
            screened.usable, kMaxCoordinateM);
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
    const std::string problem = fmt("cloud used without %zu points with infinite coordinates or beyond %.0f m",
                                    screened.replaced, kMaxCoordinateM);
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
    setProblem(problem);
  }
  if (want_robot_free)
    publishRobotFree(frame_data, msg->header);

  if (phase_ == Phase::Collecting)
  {
    bool distinct = true;
    for (const auto& f : collected_)
      distinct = distinct && maxJointDifference(f.joints, frame_data.joints) >= min_pose_change_rad_;
    if (distinct)
    {
      // The collect timeout counts from the first frame, so a camera or robot that starts late still gets
      // the whole time to show its poses.
      if (collected_.empty())
        collect_start_ = std::chrono::steady_clock::now();
      collected_.push_back(frame_data);
      ROS_INFO_NAMED(kLogger, "[%s] collected frame %zu of %d", getName().c_str(), collected_.size(),
                     frames_per_calibration_);
      setStatus(fmt("collecting frames (%zu of %d)", collected_.size(), frames_per_calibration_));
    }
    if (static_cast<int>(collected_.size()) >= frames_per_calibration_)
      runCalibration();
    return;
  }
  if (phase_ != Phase::Tracking)
    return;

  CalibrationDebug debug;
  const bool want_debug = virtual_pub_.getNumSubscribers() > 0 || aligned_pub_.getNumSubscribers() > 0;
  const CalibrationResult result = tracker_->update(frame_data, want_debug ? &debug : nullptr);
  const std::string state = Tracker::stateName(tracker_->state());
  if (!tracker_->stateChange().empty())
    ROS_INFO_NAMED(kLogger, "[%s] tracker %s", getName().c_str(), tracker_->stateChange().c_str());
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_result_ = result;
    have_result_ = true;
    tracker_state_ = state;
  }
  if (tracker_->accepted())
    accept(result, tracker_->estimate(), state);
  else
  {
    setStatus(state + (tracker_->state() == Tracker::State::Tracking ? "" : " (last result rejected: " + result.reason + ")"));
    ROS_DEBUG_NAMED(kLogger, "[%s] update rejected: %s", getName().c_str(), result.reason.c_str());
  }
  if (want_debug)
    publishDebug(debug, result.T_base_camera, msg->header.stamp);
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
  if (!sameIntrinsics(K, calibrator_->intrinsics()))
  {
    // Frames of another size cannot be solved with these intrinsics; the tracker keeps its estimate.
    if (K.width != calibrator_->intrinsics().width || K.height != calibrator_->intrinsics().height)
      collected_.clear();
    calibrator_->setIntrinsics(K);
  }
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

void CalibrationNodelet::runCalibration()
{
  Eigen::Isometry3d start;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    start = T_base_cloud_;
    status_ = fmt("calibrating with %zu frames", collected_.size());
  }
  CalibrationDebug debug;
  const CalibrationResult result = calibrator_->calibrate(collected_, start, &debug);
  const ros::Time stamp = ros::Time::now();
  collected_.clear();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_result_ = result;
    have_result_ = true;
  }
  for (const auto& w : result.warnings)
    ROS_WARN_NAMED(kLogger, "[%s] %s", getName().c_str(), w.c_str());
  if (result.converged)
  {
    ROS_INFO_NAMED(kLogger,
                   "[%s] calibrated from %d frames in %.0f ms: RMSE %.2f mm, inlier ratio %.2f, predicted 1-sigma "
                   "%.2f mm at the robot, %s",
                   getName().c_str(), result.frame_count, result.ms.total, result.rmse_m * 1e3, result.inlier_ratio,
                   result.uncertainty.displacement_m * 1e3, describePose(result.T_base_camera).c_str());
    if (mode_ == Mode::Continuous)
      tracker_->resume(result.T_base_camera);
    accept(result, result.T_base_camera, "calibrated");
    phase_ = mode_ == Mode::Continuous ? Phase::Tracking : Phase::Done;
    finishRequest(true, fmt("calibrated from %d frames: RMSE %.2f mm, inlier ratio %.2f; ", result.frame_count,
                            result.rmse_m * 1e3, result.inlier_ratio) +
                            describePose(result.T_base_camera));
    if (save_on_success_)
    {
      std::string message;
      saveResult(message);
    }
  }
  else
  {
    ROS_WARN_NAMED(kLogger, "[%s] calibration rejected: %s%s", getName().c_str(), result.reason.c_str(),
                   mode_ == Mode::Once ? " (trying again with new frames)" : "");
    setStatus("calibration rejected: " + result.reason);
    // Once mode keeps trying; continuous mode goes back to tracking from the estimate in force.
    phase_ = mode_ == Mode::Continuous ? Phase::Tracking : Phase::Collecting;
    collect_start_ = std::chrono::steady_clock::now();
    finishRequest(false, "calibration rejected: " + result.reason);
  }
  publishDebug(debug, result.T_base_camera, stamp);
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

void CalibrationNodelet::accept(const CalibrationResult& result, const Eigen::Isometry3d& T_base_cloud,
                                const std::string& how)
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    T_base_cloud_ = T_base_cloud;
    have_estimate_ = true;
    estimate_is_result_ = true;
    last_good_result_ = result;
    have_good_result_ = true;
    last_good_time_ = ros::WallTime::now();
    status_ = how + (mode_ == Mode::Once ? " (static transform published)" : "");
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
                        calibrator_->intrinsics());
  pcl::PointCloud<pcl::PointXYZ> out = *frame.cloud;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i : robot)
    out.points[static_cast<std::size_t>(i)].x = out.points[static_cast<std::size_t>(i)].y =
        out.points[static_cast<std::size_t>(i)].z = nan;
  robot_free_pub_.publish(cloudToMsg(out, header.frame_id, header.stamp));
}

}  // namespace virtual_sensor_calibration

PLUGINLIB_EXPORT_CLASS(virtual_sensor_calibration::CalibrationNodelet, nodelet::Nodelet)
