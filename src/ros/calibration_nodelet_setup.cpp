// Start-up of the calibration nodelet: its parameters, its ROS interfaces, and the camera's frames (the TF
// chain from the camera's root to the clouds' frame, and the initial guess). See calibration_nodelet.h.
#include "calibration_nodelet.h"

#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <pcl/console/print.h>
#include <ros/names.h>


namespace virtual_sensor_calibration
{
namespace
{
const char* const kLogger = kCalibrationLogger;

}  // namespace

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
    std::string key;
    model_ = loadRobotModelParam(getNodeHandle(), robot_description_param_, base_frame_, &key,
                                 settings_.virtual_sensor.mesh_simplification_m);
    base_frame_ = model_->baseFrame();
    ROS_INFO_NAMED(kLogger, "[%s] robot '%s' from %s: %zu links, %zu triangles, base frame %s", getName().c_str(),
                   model_->name().c_str(), key.c_str(), model_->linkNames().size(), model_->triangleCount(),
                   base_frame_.c_str());
    session_.reset(new CalibrationSession(model_, settings_, session_options_, nominal_intrinsics_));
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
  if (session_options_.continuous)
    tf_broadcaster_.reset(new tf2_ros::TransformBroadcaster);
  else
    static_broadcaster_.reset(new tf2_ros::StaticTransformBroadcaster);

  have_initial_ = have_initial_pose_ && initial_frame_.empty();
  session_->setInitialGuess(T_base_cloud_initial_param_);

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
                 session_options_.continuous ? "continuous" : "once", cloud_sub_.getTopic().c_str(),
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
  SessionOptions& o = session_options_;
  o.continuous = readStringParam(pnh, "mode", "continuous", L, {"once", "continuous"}) == "continuous";
  rate_hz_ = readDoubleParam(pnh, "rate", 10.0, 0.1, 1000.0, "Hz (TF broadcast in continuous mode)", L);
  max_update_rate_hz_ = readDoubleParam(pnh, "max_update_rate", 2.0, 0.01, 100.0, "Hz (tracking updates)", L);
  o.max_joint_velocity = readDoubleParam(pnh, "max_joint_velocity", 0.05, 0.0, 100.0, "rad/s", L);
  o.velocity_window_s = readDoubleParam(pnh, "joint_velocity_window", 0.2, 0.0, 2.0, "s (either side of a stamp)", L);
  joint_hold_s_ = readDoubleParam(pnh, "joint_state_tolerance", 0.25, 0.0, 5.0, "s", L);
  o.frames_per_calibration = readIntParam(pnh, "frames_per_calibration", 1, 1, 50, "frames", L);
  o.min_pose_change_rad = readDoubleParam(pnh, "min_pose_change", 0.05, 0.0, 10.0, "rad (between collected frames)", L);
  o.collect_timeout_s = readDoubleParam(pnh, "collect_timeout", 20.0, 0.0, 3600.0, "s", L);
  camera_tf_timeout_s_ = readDoubleParam(pnh, "camera_tf_timeout", 2.0, 0.0, 60.0, "s", L);
  robot_free_distance_m_ = readDoubleParam(pnh, "robot_free_distance", 0.03, 0.001, 1.0, "m", L);
  publish_initial_guess_ = readBoolParam(pnh, "publish_initial_guess", true, L);
  o.calibrate_on_start = readBoolParam(pnh, "calibrate_on_start", true, L);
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
  session_options_.moving_frames = settings_.registration.estimate_time_offset;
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
    T_base_cloud_ = T_base_cloud_initial;
    have_initial_ = true;
    have_estimate_ = true;
  }
  session_->setInitialGuess(T_base_cloud_initial);
  if (static_broadcaster_)
    sendTransform(ros::Time::now());
  frames_resolved_ = true;
  return true;
}

}  // namespace virtual_sensor_calibration
