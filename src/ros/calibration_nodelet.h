// The calibration nodelet: wiring between ROS and the core CalibrationSession (which frames are used, when a
// calibration runs, the estimate in force). Its parts of its own, each in the ROS layer beside it:
//   calibration_parameters  the ~parameters, read once at start-up
//   camera_frames           the camera's chain and the initial guess from TF, and the published transform
//   frame_intake            joint states, camera_info and clouds in, the session's frames out
//   calibration_status      what /diagnostics reports
//   debug_clouds            the clouds for rviz
//   request_gate            the ~calibrate service waiting for the worker
//
// Frames (see docs/REFERENCE.md):
//   base_frame   the robot model's base (the URDF root unless ~base_frame names another link)
//   cloud frame  the clouds' header frame (an optical frame, for example kinect2_ir_optical_frame);
//                the core estimates T_base_cloud
//   camera_frame the root of the camera's own TF tree (kinect2_link). The nodelet publishes
//                base_frame -> camera_frame, computed as T_base_camera = T_base_cloud * T_camera_cloud^-1,
//                where T_camera_cloud comes from TF (the driver's or a URDF's static transforms).
// When camera_frame is empty or equal to the cloud frame, or TF never offers camera_frame -> cloud frame
// (waited for ~camera_tf_timeout), base_frame -> cloud frame is published instead, with a warning.
//
// Threads: subscriber, timer and diagnostics callbacks run on the nodelet's single-threaded queue and
// only copy data under a mutex. The services run on the multi-threaded queue (~calibrate waits for its
// result). One worker thread does everything heavy, always on the newest cloud; it alone owns the session.
#pragma once

#include "calibration_parameters.h"
#include "calibration_status.h"
#include "camera_frames.h"
#include "debug_clouds.h"
#include "frame_intake.h"
#include "request_gate.h"

#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/session.h"

#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_srvs/Trigger.h>

#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace virtual_sensor_calibration
{
class CalibrationNodelet : public nodelet::Nodelet
{
public:
  CalibrationNodelet() = default;
  ~CalibrationNodelet() override;

private:
  void onInit() override;

  // ---- In ----
  void cloudCallback(const sensor_msgs::PointCloud2::ConstPtr& msg);
  void jointCallback(const sensor_msgs::JointState::ConstPtr& msg);
  void cameraInfoCallback(const sensor_msgs::CameraInfo::ConstPtr& msg);
  void workerLoop();
  void processCloud(const sensor_msgs::PointCloud2::ConstPtr& msg);
  /// The cloud's frame is the expected one, and the camera's frames are known (looked up on the first cloud).
  bool framesReady(const std::string& frame);
  /// Reports what the session did with a frame or a tick.
  void handle(const CalibrationSession::Update& update, const CalibrationDebug& debug);

  // ---- Out ----
  bool calibrateService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool resetService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool saveService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat);
  void sendTransform(const ros::Time& stamp);
  /// Logs (throttled, as a warning or an error) and keeps a problem with an input for the diagnostics; a non-empty
  /// `intrinsics_error` says that no intrinsics fit the clouds.
  void reportProblem(const std::string& problem, bool error = false, const std::string& intrinsics_error = "");
  void setStatus(const std::string& state);
  bool saveResult(std::string& message);

  // ---- Configuration (set in onInit, read-only afterwards) ----
  CalibrationNodeParameters params_;
  std::shared_ptr<RobotModel> model_;
  std::string base_frame_;  ///< the model's

  // ---- ROS interfaces ----
  ros::Subscriber cloud_sub_, joint_sub_, camera_info_sub_;
  DebugClouds debug_clouds_;
  ros::ServiceServer calibrate_srv_, reset_srv_, save_srv_;
  ros::Timer publish_timer_, diagnostics_timer_;
  std::unique_ptr<diagnostic_updater::Updater> updater_;
  std::unique_ptr<CameraFrameTracker> camera_frames_;  ///< TF in and out; locks itself

  // ---- Worker-only state ----
  std::unique_ptr<CalibrationSession> session_;
  bool frames_resolved_ = false;

  // ---- Shared state ----
  std::unique_ptr<FrameIntake> intake_;  ///< locks itself
  RequestGate calibrate_requests_;  ///< locks itself
  std::mutex mutex_;  ///< everything below
  std::condition_variable wake_;
  bool stop_ = false, reset_requested_ = false;
  sensor_msgs::PointCloud2::ConstPtr latest_cloud_;
  CalibrationStatus status_;
  bool have_initial_ = false;

  std::thread worker_;
};

}  // namespace virtual_sensor_calibration
