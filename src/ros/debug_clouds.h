// The calibration nodelet's clouds for rviz (docs/REFERENCE.md, "Topics"): ~virtual_cloud (the virtual scan at the
// result, base frame), ~aligned_cloud (the cropped real cloud moved by the result, base frame) and
// ~robot_free_cloud (the real cloud without the robot's points, the cloud's frame). Each is made only while
// someone subscribes.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/robot_model.h"

#include <Eigen/Geometry>
#include <ros/node_handle.h>
#include <ros/publisher.h>
#include <std_msgs/Header.h>

#include <string>

namespace virtual_sensor_calibration
{
class DebugClouds
{
public:
  void advertise(ros::NodeHandle& private_nh);
  /// Someone listens to the virtual or the aligned cloud.
  bool wanted() const { return virtual_.getNumSubscribers() > 0 || aligned_.getNumSubscribers() > 0; }
  bool robotFreeWanted() const { return robot_free_.getNumSubscribers() > 0; }

  void publish(const CalibrationDebug& debug, const Eigen::Isometry3d& T_base_cloud, const std::string& base_frame,
               const ros::Time& stamp);
  /// The frame's cloud with every point within `distance_m` of the model (at T_base_cloud) set to NaN.
  void publishRobotFree(const RobotModel& model, const CalibrationFrame& frame, const Eigen::Isometry3d& T_base_cloud,
                        double distance_m, const CameraIntrinsics& intrinsics, const std_msgs::Header& header);

private:
  ros::Publisher virtual_, aligned_, robot_free_;
};

}  // namespace virtual_sensor_calibration
