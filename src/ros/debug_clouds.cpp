#include "debug_clouds.h"

#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <pcl/common/transforms.h>
#include <sensor_msgs/PointCloud2.h>

#include <limits>
#include <vector>

namespace virtual_sensor_calibration
{
void DebugClouds::advertise(ros::NodeHandle& private_nh)
{
  virtual_ = private_nh.advertise<sensor_msgs::PointCloud2>("virtual_cloud", 1);
  aligned_ = private_nh.advertise<sensor_msgs::PointCloud2>("aligned_cloud", 1);
  robot_free_ = private_nh.advertise<sensor_msgs::PointCloud2>("robot_free_cloud", 1);
}

void DebugClouds::publish(const CalibrationDebug& debug, const Eigen::Isometry3d& T_base_cloud,
                          const std::string& base_frame, const ros::Time& stamp)
{
  if (virtual_.getNumSubscribers() > 0 && !debug.virtual_cloud_base.empty())
    virtual_.publish(cloudToMsg(debug.virtual_cloud_base, base_frame, stamp));
  if (aligned_.getNumSubscribers() > 0 && !debug.cropped_camera.empty())
  {
    pcl::PointCloud<pcl::PointXYZ> aligned;
    pcl::transformPointCloud(debug.cropped_camera, aligned, T_base_cloud.matrix().cast<float>());
    aligned_.publish(cloudToMsg(aligned, base_frame, stamp));
  }
}

void DebugClouds::publishRobotFree(const RobotModel& model, const CalibrationFrame& frame,
                                   const Eigen::Isometry3d& T_base_cloud, double distance_m,
                                   const CameraIntrinsics& intrinsics, const std_msgs::Header& header)
{
  const std::vector<int> robot =
      robotPointIndices(model, frame.joints, *frame.cloud, T_base_cloud, distance_m, intrinsics);
  pcl::PointCloud<pcl::PointXYZ> out = *frame.cloud;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i : robot)
  {
    auto& p = out[static_cast<std::size_t>(i)];
    p.x = p.y = p.z = nan;
  }
  robot_free_.publish(cloudToMsg(out, header.frame_id, header.stamp));
}

}  // namespace virtual_sensor_calibration
