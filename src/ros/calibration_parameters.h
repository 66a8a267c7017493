// The calibration nodelet's parameters (docs/REFERENCE.md, "Parameters"): read once at start-up from the private
// namespace, each logged with its unit, the core tunables through readCoreParameters(). A value out of range, of
// the wrong type or in contradiction with another is an InputError naming the parameter.
#pragma once

#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/session.h"
#include "virtual_sensor_calibration/core/settings.h"

#include <Eigen/Geometry>
#include <ros/node_handle.h>

#include <string>

namespace virtual_sensor_calibration
{
struct CalibrationNodeParameters
{
  std::string robot_description_param = "robot_description";
  std::string base_frame;         ///< empty: the URDF's root
  std::string camera_frame = "kinect2_link";
  std::string cloud_frame;        ///< empty: the first cloud's frame
  std::string initial_frame;      ///< a TF frame at the guessed pose of camera_frame, or empty
  bool have_initial_pose = false;  ///< ~initial_pose is set (then initial_frame is empty)
  Eigen::Isometry3d T_base_cloud_initial = Eigen::Isometry3d::Identity();  ///< ~initial_pose
  std::string result_file;
  SessionOptions session;
  double rate_hz = 10.0, max_update_rate_hz = 2.0, camera_tf_timeout_s = 2.0;
  double robot_free_distance_m = 0.03, joint_hold_s = 0.25;
  bool publish_initial_guess = true, save_on_success = false;
  CalibrationSettings settings;
  std::string camera_info_topic;  ///< empty: no subscription
  CameraIntrinsics nominal_intrinsics;  ///< ~image_width ... ~cy, or the Kinect V2 defaults
  bool have_nominal_intrinsics = false;  ///< any of those parameters is set
};

/// Reads and logs the parameters of `pnh` (the node's private namespace); `nh` resolves the cloud topic beside which
/// camera_info is looked for. Throws InputError.
CalibrationNodeParameters readCalibrationNodeParameters(const ros::NodeHandle& nh, const ros::NodeHandle& pnh,
                                                        const std::string& logger);

}  // namespace virtual_sensor_calibration
