// The calibration nodelet: wiring between ROS and the core CalibrationSession (which frames are used, when a
// calibration runs, the estimate in force). calibration_nodelet.cpp holds the start-up, the callbacks and the
// worker; calibration_nodelet_outputs.cpp what goes out (TF, clouds, services, diagnostics, result files).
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
// Intrinsics (IntrinsicsResolver): the latest message on ~camera_info_topic, else the ~image_width ... ~cy
// parameters when any is set, else fitted from the organized cloud, else the Kinect V2 defaults. A size that
// disagrees with the cloud's is reported (diagnostics ERROR) and the cloud is not used.
//
// Threads: subscriber, timer and diagnostics callbacks run on the nodelet's single-threaded queue and
// only copy data under a mutex. The services run on the multi-threaded queue (~calibrate waits for its
// result). One worker thread does everything heavy, always on the newest cloud; it alone owns the session.
#pragma once

#include "virtual_sensor_calibration/camera_info.h"
#include "virtual_sensor_calibration/joint_state_buffer.h"
#include "virtual_sensor_calibration/robot_model.h"
#include "virtual_sensor_calibration/session.h"

#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace virtual_sensor_calibration
{
/// The nodelet's rosconsole name.
constexpr const char* kCalibrationLogger = "calibration";
/// printf-style formatting into a std::string.
std::string fmt(const char* format, ...) __attribute__((format(printf, 1, 2)));

class CalibrationNodelet : public nodelet::Nodelet
{
public:
  CalibrationNodelet() = default;
  ~CalibrationNodelet() override;

private:
  void onInit() override;
  void readParameters();

  // ---- In (calibration_nodelet.cpp) ----
  void cloudCallback(const sensor_msgs::PointCloud2::ConstPtr& msg);
  void jointCallback(const sensor_msgs::JointState::ConstPtr& msg);
  void cameraInfoCallback(const sensor_msgs::CameraInfo::ConstPtr& msg);
  void workerLoop();
  void processCloud(const sensor_msgs::PointCloud2::ConstPtr& msg);
  bool resolveFrames(const std::string& cloud_frame);
  bool applyIntrinsics(const pcl::PointCloud<pcl::PointXYZ>& cloud);
  /// Reports what the session did with a frame or a tick.
  void handle(const CalibrationSession::Update& update, const CalibrationDebug& debug);

  // ---- Out (calibration_nodelet_outputs.cpp) ----
  void publishTimer(const ros::TimerEvent&);
  void diagnosticsTimer(const ros::TimerEvent&);
  bool calibrateService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool resetService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  bool saveService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat);
  void finishRequest(bool success, const std::string& message);
  void accept(const CalibrationResult& result, const Eigen::Isometry3d& T_base_cloud);
  void publishDebug(const CalibrationDebug& debug, const Eigen::Isometry3d& T_base_cloud, const ros::Time& stamp);
  void publishRobotFree(const CalibrationFrame& frame, const std_msgs::Header& header);
  void sendTransform(const ros::Time& stamp);
  void setProblem(const std::string& problem);
  void setStatus(const std::string& status);
  bool saveResult(std::string& message);

  // ---- Configuration (set in onInit, read-only afterwards) ----
  std::string robot_description_param_, base_frame_, camera_frame_, cloud_frame_param_, initial_frame_, result_file_;
  SessionOptions session_options_;
  double rate_hz_ = 10.0, max_update_rate_hz_ = 2.0, camera_tf_timeout_s_ = 2.0;
  double robot_free_distance_m_ = 0.03, joint_hold_s_ = 0.25;
  bool publish_initial_guess_ = true, save_on_success_ = false;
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
  std::unique_ptr<CalibrationSession> session_;
  IntrinsicsResolver intrinsics_resolver_;
  std::uint64_t camera_info_applied_ = 0;  ///< camera_info_version_ given to the resolver
  std::string intrinsics_logged_;
  bool frames_resolved_ = false;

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

}  // namespace virtual_sensor_calibration
