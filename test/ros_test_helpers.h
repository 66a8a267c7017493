// Shared pieces of the rostests: TF and diagnostics watchers, fixture loading, pose errors.
#pragma once

#include "fixtures.h"

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/frame_io.h"

#include <diagnostic_msgs/DiagnosticArray.h>
#include <pcl_conversions/pcl_conversions.h>
#include <ros/ros.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2_eigen/tf2_eigen.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <map>
#include <mutex>
#include <string>

namespace vsc_test
{
namespace vsc = virtual_sensor_calibration;

/// Kinect V2-like internal transform used by the tests: camera body -> optical frame with an offset.
inline Eigen::Isometry3d testCameraToCloud()
{
  return vsc::poseFromXyzRpy(Eigen::Vector3d(0.0, 0.052, 0.0), Eigen::Vector3d(-M_PI / 2, 0.0, -M_PI / 2));
}

inline sensor_msgs::PointCloud2 toMsg(const pcl::PointCloud<pcl::PointXYZ>& cloud, const std::string& frame)
{
  sensor_msgs::PointCloud2 msg;
  pcl::toROSMsg(cloud, msg);
  msg.header.frame_id = frame;
  return msg;
}

inline sensor_msgs::JointState jointMsg(const vsc::JointPositions& q)
{
  sensor_msgs::JointState msg;
  for (const auto& kv : q)
  {
    msg.name.push_back(kv.first);
    msg.position.push_back(kv.second);
  }
  return msg;
}

struct PoseError
{
  double translation_m;
  double rotation_deg;
};

inline PoseError poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b)
{
  return {(a.translation() - b.translation()).norm(), vsc::rotationAngleRad(a.linear(), b.linear()) * vsc::kRadToDeg};
}

/// Latest diagnostic status per status name.
class DiagnosticsWatcher
{
public:
  explicit DiagnosticsWatcher(ros::NodeHandle& nh)
  {
    sub_ = nh.subscribe("/diagnostics", 50, &DiagnosticsWatcher::callback, this);
  }
  /// The latest status whose name contains `node`, and whether there is one.
  bool latest(const std::string& node, diagnostic_msgs::DiagnosticStatus& out)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& kv : statuses_)
      if (kv.first.find(node) != std::string::npos)
      {
        out = kv.second;
        return true;
      }
    return false;
  }
  static std::string value(const diagnostic_msgs::DiagnosticStatus& s, const std::string& key)
  {
    for (const auto& kv : s.values)
      if (kv.key == key)
        return kv.value;
    return "";
  }
  /// Waits until the status of `node` has a message containing `text`. Returns the last message seen.
  bool waitForMessage(const std::string& node, const std::string& text, double timeout_s, std::string& last)
  {
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
    while (ros::ok() && ros::WallTime::now() < end)
    {
      diagnostic_msgs::DiagnosticStatus s;
      if (latest(node, s))
      {
        last = s.message;
        if (s.message.find(text) != std::string::npos)
          return true;
      }
      ros::WallDuration(0.1).sleep();
    }
    return false;
  }

  /// Waits until the status of `node` has `key` with a value containing `text`. Returns the last value seen.
  bool waitForValue(const std::string& node, const std::string& key, const std::string& text, double timeout_s,
                    std::string& last)
  {
    const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
    while (ros::ok() && ros::WallTime::now() < end)
    {
      diagnostic_msgs::DiagnosticStatus s;
      if (latest(node, s))
      {
        last = value(s, key);
        if (last.find(text) != std::string::npos)
          return true;
      }
      ros::WallDuration(0.1).sleep();
    }
    return false;
  }

private:
  void callback(const diagnostic_msgs::DiagnosticArray::ConstPtr& msg)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& s : msg->status)
      statuses_[s.name] = s;
  }
  ros::Subscriber sub_;
  std::mutex mutex_;
  std::map<std::string, diagnostic_msgs::DiagnosticStatus> statuses_;
};

/// TF lookup at the latest time; false when not available.
inline bool lookup(tf2_ros::Buffer& buffer, const std::string& parent, const std::string& child, Eigen::Isometry3d& T)
{
  try
  {
    T = tf2::transformToEigen(buffer.lookupTransform(parent, child, ros::Time(0)));
    return true;
  }
  catch (const tf2::TransformException&)
  {
    return false;
  }
}

}  // namespace vsc_test
