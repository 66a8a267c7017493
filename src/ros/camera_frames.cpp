#include "camera_frames.h"

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <ros/console.h>

namespace virtual_sensor_calibration
{
CameraFrameTracker::CameraFrameTracker(ros::NodeHandle& nh, const CameraFrameRequest& request, bool static_transform,
                                       const std::string& logger, const std::string& log_prefix)
  : request_(request), logger_(logger), prefix_(log_prefix), buffer_(ros::Duration(30.0)), listener_(buffer_, nh)
{
  if (static_transform)
    static_broadcaster_.reset(new tf2_ros::StaticTransformBroadcaster);
  else
    broadcaster_.reset(new tf2_ros::TransformBroadcaster);
}

CameraFrames CameraFrameTracker::frames() const
{
  std::lock_guard<std::mutex> lock(mutex_);
  return frames_;
}

bool CameraFrameTracker::ready(const std::string& cloud_frame, bool& resolved_now, std::string& problem)
{
  resolved_now = false;
  std::string known;
  bool resolved;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    resolved = !frames_.child_frame.empty();
    known = resolved ? frames_.cloud_frame : request_.cloud_frame;
  }
  if (!known.empty() && cloud_frame != known)
  {
    problem = "cloud in frame '" + cloud_frame + "', expected '" + known + "'";
    return false;
  }
  if (resolved)
    return true;
  resolved_now = resolve(cloud_frame, problem);
  return resolved_now;
}

bool CameraFrameTracker::resolve(const std::string& cloud_frame, std::string& problem)
{
  const CameraFrameRequest& r = request_;
  const char* prefix = prefix_.c_str();
  const ros::Duration timeout(r.timeout_s);
  CameraFrames out;
  out.cloud_frame = out.child_frame = cloud_frame;
  if (!r.camera_frame.empty() && r.camera_frame != cloud_frame)
  {
    if (buffer_.canTransform(r.camera_frame, cloud_frame, ros::Time(0), timeout))
    {
      out.T_camera_cloud = eigenFromTransform(buffer_.lookupTransform(r.camera_frame, cloud_frame, ros::Time(0)).transform);
      out.child_frame = r.camera_frame;
      ROS_INFO_NAMED(logger_, "%s %s -> %s from TF: %s", prefix, r.camera_frame.c_str(), cloud_frame.c_str(),
                     describePose(out.T_camera_cloud).c_str());
    }
    else if (!r.initial_frame.empty())
    {
      // The guess is the pose of camera_frame; without the camera's own chain it cannot be turned into the
      // pose of the cloud's frame, and taking it as that would be silently off by the optical rotation.
      problem = "no TF " + r.camera_frame + " -> " + cloud_frame +
                ": ~initial_frame gives the pose of ~camera_frame, which needs the camera's own "
                "frames (kinect2_bridge publish_tf:=true), or give ~initial_pose of the cloud frame";
      return false;
    }
    else
      ROS_WARN_NAMED(logger_,
                     "%s no TF %s -> %s after %.1f s (is the camera driver publishing its frames?): publishing %s -> %s "
                     "directly instead of %s -> %s",
                     prefix, r.camera_frame.c_str(), cloud_frame.c_str(), r.timeout_s, r.base_frame.c_str(),
                     cloud_frame.c_str(), r.base_frame.c_str(), r.camera_frame.c_str());
  }
  out.T_base_cloud_initial = r.T_base_cloud_initial;
  if (!r.initial_frame.empty())
  {
    if (!buffer_.canTransform(r.base_frame, r.initial_frame, ros::Time(0), timeout))
    {
      problem = "waiting for TF " + r.base_frame + " -> " + r.initial_frame + " (~initial_frame)";
      return false;
    }
    const Eigen::Isometry3d T_base_initial =
        eigenFromTransform(buffer_.lookupTransform(r.base_frame, r.initial_frame, ros::Time(0)).transform);
    out.T_base_cloud_initial = T_base_initial * out.T_camera_cloud;
    ROS_INFO_NAMED(logger_, "%s initial guess from TF frame %s: %s", prefix, r.initial_frame.c_str(),
                   describePose(T_base_initial).c_str());
  }
  ROS_INFO_NAMED(logger_, "%s initial guess of %s in %s: %s", prefix, cloud_frame.c_str(), r.base_frame.c_str(),
                 describePose(out.T_base_cloud_initial).c_str());
  std::lock_guard<std::mutex> lock(mutex_);
  frames_ = out;
  return true;
}

void CameraFrameTracker::publish(const Eigen::Isometry3d& T_base_cloud, const ros::Time& stamp)
{
  const CameraFrames f = frames();
  if (f.child_frame.empty())
    return;
  const auto t = stampedTransform(T_base_cloud * f.T_camera_cloud.inverse(), request_.base_frame, f.child_frame, stamp);
  if (broadcaster_)
    broadcaster_->sendTransform(t);
  else
    static_broadcaster_->sendTransform(t);
}

}  // namespace virtual_sensor_calibration
