// The calibration nodelet: start-up, the callbacks that copy messages, the worker that turns clouds into frames
// for the session, and what goes out (TF, clouds, services, diagnostics, result files). See calibration_nodelet.h.
#include "calibration_nodelet.h"

#include "virtual_sensor_calibration/core/frame_io.h"
#include "virtual_sensor_calibration/core/result_io.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <pcl/console/print.h>
#include <pluginlib/class_list_macros.hpp>

#include <chrono>

namespace virtual_sensor_calibration
{
namespace
{
const char* const kLogger = "calibration";

double steadySeconds()
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

// ---- Start and stop ------------------------------------------------------------------------------------

CalibrationNodelet::~CalibrationNodelet()
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  calibrate_requests_.stop();
  if (worker_.joinable())
    worker_.join();
}

void CalibrationNodelet::onInit()
{
  installRosLogSink();
  // PCL prints its own notes (for example RANSAC finding no plane) to stderr; the nodelet reports for itself.
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  ros::NodeHandle& nh = getNodeHandle();
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  const CalibrationNodeParameters& p = params_;
  try
  {
    ROS_INFO_NAMED(kLogger, "[%s] parameters in force:", getName().c_str());
    params_ = readCalibrationNodeParameters(nh, pnh, kLogger);
    std::string key;
    model_ = loadRobotModelParam(nh, p.robot_description_param, p.base_frame, &key,
                                 p.settings.virtual_sensor.mesh_simplification_m);
    base_frame_ = model_->baseFrame();
    ROS_INFO_NAMED(kLogger, "[%s] robot '%s' from %s: %zu links, %zu triangles, base frame %s", getName().c_str(),
                   model_->name().c_str(), key.c_str(), model_->linkNames().size(), model_->triangleCount(),
                   base_frame_.c_str());
    checkMissingJointPositions(p.session.missing_joint_positions, model_->activeJointNames(),
                               "parameter " + pnh.resolveName("missing_joint_positions"));
    session_.reset(new CalibrationSession(model_, p.settings, p.session, p.nominal_intrinsics));
  }
  catch (const std::exception& e)
  {
    ROS_FATAL_NAMED(kLogger, "[%s] not started: %s", getName().c_str(), e.what());
    throw;  // the nodelet loader reports the failure and unloads this nodelet
  }
  intake_.reset(new FrameIntake(model_->activeJointNames(), p.session, p.joint_hold_s,
                                static_cast<std::size_t>(p.settings.quality.min_points)));
  if (p.have_nominal_intrinsics)
    intake_->setNominal(p.nominal_intrinsics, "the ~image_width ... ~cy parameters");
  if (!p.camera_info_topic.empty())
  {
    intake_->setCameraInfoTopic(nh.resolveName(p.camera_info_topic));
    camera_info_sub_ = nh.subscribe(p.camera_info_topic, 1, &CalibrationNodelet::cameraInfoCallback, this);
  }

  camera_frames_.reset(new CameraFrameTracker(nh,
                                              {base_frame_, p.camera_frame, p.cloud_frame, p.initial_frame,
                                               p.T_base_cloud_initial, p.camera_tf_timeout_s},
                                              !p.session.continuous, kLogger, "[" + getName() + "]"));
  have_initial_ = p.have_initial_pose && p.initial_frame.empty();
  session_->setInitialGuess(p.T_base_cloud_initial);

  debug_clouds_.advertise(pnh);
  updater_.reset(new diagnostic_updater::Updater(nh, pnh, getName()));
  updater_->setHardwareID(p.camera_frame.empty() ? "camera" : p.camera_frame);
  updater_->add("calibration", this, &CalibrationNodelet::diagnose);
  ros::NodeHandle& mt_pnh = getMTPrivateNodeHandle();
  calibrate_srv_ = mt_pnh.advertiseService("calibrate", &CalibrationNodelet::calibrateService, this);
  reset_srv_ = mt_pnh.advertiseService("reset", &CalibrationNodelet::resetService, this);
  save_srv_ = mt_pnh.advertiseService("save", &CalibrationNodelet::saveService, this);

  worker_ = std::thread(&CalibrationNodelet::workerLoop, this);

  publish_timer_ = nh.createTimer(ros::Duration(1.0 / p.rate_hz), [this](const ros::TimerEvent&) {
    if (params_.session.continuous)
      sendTransform(ros::Time::now());
  });
  diagnostics_timer_ = nh.createTimer(ros::Duration(0.5), [this](const ros::TimerEvent&) { updater_->update(); });
  cloud_sub_ = nh.subscribe("points", 2, &CalibrationNodelet::cloudCallback, this);
  joint_sub_ = nh.subscribe("joint_states", 200, &CalibrationNodelet::jointCallback, this);

  ROS_INFO_NAMED(kLogger, "[%s] %s mode: calibrating %s from %s; publishing %s -> %s", getName().c_str(),
                 p.session.continuous ? "continuous" : "once", cloud_sub_.getTopic().c_str(),
                 joint_sub_.getTopic().c_str(), base_frame_.c_str(),
                 p.camera_frame.empty() ? "(the cloud frame)" : p.camera_frame.c_str());
  ROS_INFO_NAMED(kLogger, "[%s] intrinsics: %s", getName().c_str(), intake_->plan().c_str());
}

// ---- Callbacks: copy and return --------------------------------------------------------------------------

void CalibrationNodelet::cloudCallback(const sensor_msgs::PointCloud2::ConstPtr& msg)
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    latest_cloud_ = msg;
    ++status_.clouds_received;
  }
  wake_.notify_one();
}

void CalibrationNodelet::jointCallback(const sensor_msgs::JointState::ConstPtr& msg)
{
  std::string error;
  if (!intake_->addJointState(*msg, error))
    reportProblem("joint state ignored: " + error);
}

void CalibrationNodelet::cameraInfoCallback(const sensor_msgs::CameraInfo::ConstPtr& msg)
{
  try
  {
    intake_->addCameraInfo(*msg);
  }
  catch (const InputError& e)
  {
    reportProblem(std::string("camera_info ignored: ") + e.what());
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
    bool reset = false;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait_for(lock, std::chrono::milliseconds(100),
                     [&] { return stop_ || latest_cloud_ || reset_requested_ || calibrate_requests_.pending(); });
      if (stop_)
        break;
      std::swap(reset, reset_requested_);
      msg = latest_cloud_;
      latest_cloud_.reset();
    }
    try
    {
      if (reset)
      {
        session_->reset();
        std::lock_guard<std::mutex> lock(mutex_);
        status_.recordReset(session_->estimate(), have_initial_, session_->trackerState());
        ROS_INFO_NAMED(kLogger, "[%s] reset to the initial guess", getName().c_str());
      }
      if (reset && !params_.session.continuous)
        sendTransform(ros::Time::now());
      if (calibrate_requests_.pending() && session_->phase() != CalibrationSession::Phase::Collecting)
        session_->startCollecting(steadySeconds());
      // A collection that found too few distinct poses calibrates with what it has.
      CalibrationDebug debug;
      handle(session_->tick(steadySeconds(), &debug), debug);
      if (!msg)
        continue;
      const bool tracking = session_->phase() == CalibrationSession::Phase::Tracking;
      if (tracking)
      {
        const double period = 1.0 / params_.max_update_rate_hz;
        const double since = std::chrono::duration<double>(Clock::now() - last_update).count();
        if (since < period)
        {
          std::this_thread::sleep_for(std::chrono::duration<double>(period - since));
          std::lock_guard<std::mutex> lock(mutex_);  // a newer cloud may have come in meanwhile
          if (latest_cloud_)
            msg = std::move(latest_cloud_);
        }
        last_update = Clock::now();
      }
      processCloud(msg);
      if (tracking && !msg->header.stamp.isZero())
      {
        std::lock_guard<std::mutex> lock(mutex_);
        status_.recordTrackingUpdate((ros::Time::now() - msg->header.stamp).toSec() * 1e3);
      }
    }
    catch (const std::exception& e)
    {
      reportProblem(std::string("frame skipped: ") + e.what(), true);
    }
  }
}

void CalibrationNodelet::handle(const CalibrationSession::Update& update, const CalibrationDebug& debug)
{
  if (!update.status.empty())
    setStatus(update.status + (!params_.session.continuous && update.accepted ? " (static transform published)" : ""));
  if (!update.ran)
    return;
  const CalibrationResult& result = update.result;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    status_.recordResult(result, update.accepted, session_->estimate(), session_->trackerState());
  }
  if (update.accepted && !params_.session.continuous)
    sendTransform(ros::Time::now());
  if (update.full_calibration)
  {
    calibrate_requests_.answer(update.accepted, describeCalibration(result, update.accepted));
    std::string message;
    if (update.accepted && params_.save_on_success)
      saveResult(message);
  }
  debug_clouds_.publish(debug, result.T_base_camera, base_frame_, ros::Time::now());
}

bool CalibrationNodelet::framesReady(const std::string& frame)
{
  if (!frames_resolved_)
    setStatus("waiting for TF");
  bool resolved_now = false;
  std::string problem;
  if (!camera_frames_->ready(frame, resolved_now, problem))
  {
    reportProblem(problem);
    return false;
  }
  if (!resolved_now)
    return true;
  const Eigen::Isometry3d T_base_cloud_initial = camera_frames_->frames().T_base_cloud_initial;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    status_.T_base_cloud = T_base_cloud_initial;
    have_initial_ = status_.have_estimate = true;
  }
  session_->setInitialGuess(T_base_cloud_initial);
  if (!params_.session.continuous)
    sendTransform(ros::Time::now());
  frames_resolved_ = true;
  setStatus(session_->phase() == CalibrationSession::Phase::Collecting ? "collecting frames" : "waiting for a usable frame");
  return true;
}

void CalibrationNodelet::processCloud(const sensor_msgs::PointCloud2::ConstPtr& msg)
{
  if (msg->header.frame_id.empty())
    return reportProblem("cloud ignored: no frame_id");
  if (!framesReady(msg->header.frame_id))
    return;
  const bool want_robot_free = debug_clouds_.robotFreeWanted();
  if (!session_->wantsFrames() && !want_robot_free)
    return;

  const double stamp = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
  CalibrationFrame frame;
  const FrameIntake::Outcome in = intake_->frameOf(*msg, stamp, "cloud on " + cloud_sub_.getTopic(), frame);
  if (!in.problem.empty())
    return reportProblem(in.intrinsics_failed ? "cloud not used: " + in.problem : in.problem, in.intrinsics_failed,
                         in.intrinsics_failed ? in.problem : "");
  session_->setIntrinsics(in.intrinsics.intrinsics);
  if (in.intrinsics_changed)
    ROS_INFO_NAMED(kLogger, "[%s] intrinsics in use: %s", getName().c_str(), intake_->describe(in.intrinsics).c_str());
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++status_.clouds_used;
    if ((ros::WallTime::now() - status_.problem_time).toSec() > 1.0)
      status_.problem.clear();
    status_.intrinsics_in_use = in.intrinsics.summary();
    status_.intrinsics_source = intrinsicsSourceName(in.intrinsics.source);
    status_.intrinsics_error.clear();
  }
  if (in.replaced > 0)
    reportProblem("cloud used without " + replacedPointsText(in.replaced));
  if (want_robot_free)
    debug_clouds_.publishRobotFree(*model_, frame, session_->estimate(), params_.robot_free_distance_m,
                                   session_->calibrator().intrinsics(), msg->header);
  if (!session_->wantsFrames())
    return;
  const bool collecting = session_->phase() == CalibrationSession::Phase::Collecting;
  CalibrationDebug debug;
  const bool want_debug = collecting || debug_clouds_.wanted();
  handle(session_->addFrame(frame, steadySeconds(), want_debug ? &debug : nullptr), debug);
}

// ---- Out -----------------------------------------------------------------------------------------------

void CalibrationNodelet::sendTransform(const ros::Time& stamp)
{
  Eigen::Isometry3d T_base_cloud;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!status_.have_estimate || (!status_.estimate_is_result && !params_.publish_initial_guess))
      return;
    T_base_cloud = status_.T_base_cloud;
  }
  camera_frames_->publish(T_base_cloud, stamp);
}

void CalibrationNodelet::reportProblem(const std::string& problem, bool error, const std::string& intrinsics_error)
{
  if (error)
    ROS_ERROR_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
  else
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] %s", getName().c_str(), problem.c_str());
  std::lock_guard<std::mutex> lock(mutex_);
  status_.setProblem(problem);
  if (!intrinsics_error.empty())
    status_.intrinsics_error = intrinsics_error;
}

void CalibrationNodelet::setStatus(const std::string& state)
{
  std::lock_guard<std::mutex> lock(mutex_);
  status_.state = state;
}

bool CalibrationNodelet::calibrateService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res)
{
  const auto wake = [this] {
    { std::lock_guard<std::mutex> lock(mutex_); }  // the worker is waiting, or will see the request
    wake_.notify_one();
  };
  bool success = false;
  calibrate_requests_.ask(params_.session.collect_timeout_s + 120.0, wake, success, res.message);
  res.success = success;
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
  const CameraFrames frames = camera_frames_->frames();
  ResultRecord record;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!status_.have_good_result)
    {
      message = "no accepted calibration to save yet";
      return false;
    }
    CalibrationResult result = status_.last_good_result;
    result.T_base_camera = status_.T_base_cloud;
    record = makeRecord(result, base_frame_, frames.child_frame, frames.T_camera_cloud.inverse());
  }
  const bool saved = saveResultFiles(record, params_.result_file, model_.get(), message);
  if (saved)
    ROS_INFO_NAMED(kLogger, "[%s] %s", getName().c_str(), message.c_str());
  else
    ROS_ERROR_NAMED(kLogger, "[%s] %s", getName().c_str(), message.c_str());
  return saved;
}

void CalibrationNodelet::diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat)
{
  StatusContext context;
  intake_->describe(context);
  context.continuous = params_.session.continuous;
  context.base_frame = base_frame_;
  context.cloud_topic = cloud_sub_.getTopic();
  context.joint_topic = joint_sub_.getTopic();
  context.child_frame = camera_frames_->frames().child_frame;
  std::lock_guard<std::mutex> lock(mutex_);
  reportCalibrationStatus(status_, context, stat);
}

}  // namespace virtual_sensor_calibration

PLUGINLIB_EXPORT_CLASS(virtual_sensor_calibration::CalibrationNodelet, nodelet::Nodelet)
