#include "calibration_parameters.h"

#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <ros/console.h>
#include <ros/names.h>

namespace virtual_sensor_calibration
{
CalibrationNodeParameters readCalibrationNodeParameters(const ros::NodeHandle& nh, const ros::NodeHandle& pnh,
                                                        const std::string& logger)
{
  const std::string& L = logger;
  CalibrationNodeParameters p;
  p.robot_description_param = readStringParam(pnh, "robot_description", "robot_description", L);
  p.base_frame = readStringParam(pnh, "base_frame", "", L);
  p.camera_frame = readStringParam(pnh, "camera_frame", "kinect2_link", L);
  p.cloud_frame = readStringParam(pnh, "cloud_frame", "", L);
  p.initial_frame = readStringParam(pnh, "initial_frame", "", L);
  p.have_initial_pose = readPoseParam(pnh, "initial_pose", p.T_base_cloud_initial);
  if (p.have_initial_pose)
    ROS_INFO_NAMED(L, "initial_pose = %s (pose of the cloud frame in the base frame)",
                   describePose(p.T_base_cloud_initial).c_str());
  if (p.have_initial_pose && !p.initial_frame.empty())
    throw InputError("set either ~initial_pose or ~initial_frame, not both");
  if (!p.have_initial_pose && p.initial_frame.empty())
    throw InputError("no initial guess: set ~initial_pose (\"x y z roll pitch yaw\" of the cloud frame in the base "
                     "frame, m and rad) or ~initial_frame (a TF frame at the guessed pose of ~camera_frame)");
  SessionOptions& o = p.session;
  o.continuous = readStringParam(pnh, "mode", "continuous", L, {"once", "continuous"}) == "continuous";
  p.rate_hz = readDoubleParam(pnh, "rate", 10.0, 0.1, 1000.0, "Hz (TF broadcast in continuous mode)", L);
  p.max_update_rate_hz = readDoubleParam(pnh, "max_update_rate", 2.0, 0.01, 100.0, "Hz (tracking updates)", L);
  o.max_joint_velocity = readDoubleParam(pnh, "max_joint_velocity", 0.05, 0.0, 100.0, "rad/s", L);
  o.velocity_window_s = readDoubleParam(pnh, "joint_velocity_window", 0.2, 0.0, 2.0, "s (either side of a stamp)", L);
  p.joint_hold_s = readDoubleParam(pnh, "joint_state_tolerance", 0.25, 0.0, 5.0, "s", L);
  o.frames_per_calibration = readIntParam(pnh, "frames_per_calibration", 1, 1, 50, "frames", L);
  o.min_pose_change_rad = readDoubleParam(pnh, "min_pose_change", 0.05, 0.0, 10.0, "rad (between collected frames)", L);
  o.collect_timeout_s = readDoubleParam(pnh, "collect_timeout", 20.0, 0.0, 3600.0, "s", L);
  o.missing_joint_positions = readNumberMapParam(pnh, "missing_joint_positions", "(rad or m)", L);
  p.camera_tf_timeout_s = readDoubleParam(pnh, "camera_tf_timeout", 2.0, 0.0, 60.0, "s", L);
  p.robot_free_distance_m = readDoubleParam(pnh, "robot_free_distance", 0.03, 0.001, 1.0, "m", L);
  p.publish_initial_guess = readBoolParam(pnh, "publish_initial_guess", true, L);
  o.calibrate_on_start = readBoolParam(pnh, "calibrate_on_start", true, L);
  p.save_on_success = readBoolParam(pnh, "save_on_success", false, L);
  const std::string default_result =
      "~/.ros/virtual_sensor_calibration_" + (p.camera_frame.empty() ? std::string("camera") : p.camera_frame) + ".yaml";
  p.result_file = expandHome(readStringParam(pnh, "result_file", default_result, L));
  // Beside the cloud: kinect2_bridge publishes /kinect2/sd/camera_info next to /kinect2/sd/points.
  const std::string cloud_topic = nh.resolveName("points");
  p.camera_info_topic = readStringParam(
      pnh, "camera_info_topic", ros::names::append(ros::names::parentNamespace(cloud_topic), "camera_info"), L);
  for (const char* name : {"image_width", "image_height", "fx", "fy", "cx", "cy"})
    p.have_nominal_intrinsics = p.have_nominal_intrinsics || pnh.hasParam(name);
  if (p.have_nominal_intrinsics)
  {
    CameraIntrinsics& K = p.nominal_intrinsics;
    K.width = readIntParam(pnh, "image_width", K.width, 1, 20000, "px", L);
    K.height = readIntParam(pnh, "image_height", K.height, 1, 20000, "px", L);
    K.fx = readDoubleParam(pnh, "fx", K.fx, 1.0, 1e5, "px", L);
    K.fy = readDoubleParam(pnh, "fy", K.fy, 1.0, 1e5, "px", L);
    K.cx = readDoubleParam(pnh, "cx", K.cx, -1e5, 1e5, "px", L);
    K.cy = readDoubleParam(pnh, "cy", K.cy, -1e5, 1e5, "px", L);
  }
  else
    ROS_INFO_NAMED(L, "image_width, image_height, fx, fy, cx, cy: not set (the intrinsics come from camera_info "
                      "or are fitted from the organized cloud)");
  readCoreParameters(pnh, p.settings, L);
  o.moving_frames = p.settings.registration.estimate_time_offset;
  warnUnknownParams(pnh,
                    {"robot_description", "base_frame", "camera_frame", "cloud_frame", "initial_frame", "initial_pose",
                     "mode", "rate", "max_update_rate", "max_joint_velocity", "joint_velocity_window",
                     "joint_state_tolerance", "frames_per_calibration", "min_pose_change", "collect_timeout",
                     "missing_joint_positions",
                     "camera_tf_timeout", "robot_free_distance", "publish_initial_guess", "calibrate_on_start",
                     "save_on_success", "result_file", "camera_info_topic", "image_width", "image_height", "fx", "fy",
                     "cx", "cy", "diagnostic_period"},
                    L);
  return p;
}

}  // namespace virtual_sensor_calibration
