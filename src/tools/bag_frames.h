// Frames for `calibrate --bag`: the clouds of a recorded bag at which the robot held still, at distinct poses,
// chosen by the rules of the nodelet (CalibrationSession: frameJointsAt, distinctPose), with the bag's
// camera_info and TF.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/session.h"

#include <optional>
#include <ostream>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
namespace tools
{
struct BagOptions
{
  std::string path;
  std::string cloud_topic = "/kinect2/sd/points";
  std::string joint_topic = "/joint_states";
  std::string camera_info_topic;  ///< empty: beside the cloud topic (.../camera_info)
  std::string tf_topic = "/tf";
  std::string tf_static_topic = "/tf_static";
  std::string camera_frame;  ///< the camera's root frame; with TF for it, the result is for this frame
  std::string initial_frame;  ///< a TF frame at the guessed pose of camera_frame (or of the cloud frame)
  std::string base_frame;  ///< the robot's base frame (for initial_frame)
  int max_frames = 5;
  SessionOptions rules;  ///< still and distinct: max_joint_velocity, velocity_window_s, min_pose_change_rad
};

struct BagFrames
{
  std::vector<CalibrationFrame> frames;
  std::vector<double> stamps_s;
  std::string cloud_frame;
  std::optional<CameraIntrinsics> camera_info;  ///< the last camera_info in the bag
  std::string camera_info_origin;
  /// camera_frame -> cloud frame from the bag's TF, when camera_frame is given and TF has it.
  std::optional<Eigen::Isometry3d> T_camera_cloud;
  /// The guess from initial_frame: the pose of the cloud frame in the base frame.
  std::optional<Eigen::Isometry3d> T_base_cloud_initial;
  std::size_t clouds = 0, joint_messages = 0, moving = 0, same_pose = 0, unusable = 0;
};

/// Reads the bag in time order. Throws InputError naming the bag and topic when it cannot be read, has no
/// cloud or joint state on the topics, or no still frame; prints progress to `progress`.
BagFrames readBagFrames(const BagOptions& options, const RobotModel& model, std::ostream& progress);

}  // namespace tools
}  // namespace virtual_sensor_calibration
