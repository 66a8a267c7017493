#include "frame_intake.h"

#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <utility>

namespace virtual_sensor_calibration
{
FrameIntake::FrameIntake(std::vector<std::string> active_joints, const SessionOptions& rules, double joint_hold_s,
                         std::size_t min_points)
  : active_joints_(std::move(active_joints)), rules_(rules), min_points_(min_points), joints_(5.0, joint_hold_s)
{
}

void FrameIntake::setNominal(const CameraIntrinsics& intrinsics, const std::string& origin)
{
  resolver_.setNominal(intrinsics, origin);
  nominal_ = origin + " (" + describeIntrinsics(intrinsics) + ")";
}

std::string FrameIntake::plan() const
{
  const std::string fallback = nominal_.empty() ? "fitted from the organized cloud" : nominal_;
  return topic_.empty() ? fallback : "camera_info on " + topic_ + " once it comes, until then " + fallback;
}

bool FrameIntake::addJointState(const sensor_msgs::JointState& msg, std::string& error)
{
  const double stamp = msg.header.stamp.isZero() ? ros::Time::now().toSec() : msg.header.stamp.toSec();
  std::lock_guard<std::mutex> lock(mutex_);
  if (!joints_.add(stamp, msg.name, msg.position, &error))
    return false;
  last_joint_time_ = ros::WallTime::now();
  return true;
}

void FrameIntake::addCameraInfo(const sensor_msgs::CameraInfo& msg)
{
  const CameraIntrinsics K = intrinsicsFromCameraInfo(msg, "camera_info on " + topic_);
  std::lock_guard<std::mutex> lock(mutex_);
  ++camera_info_messages_;
  if (camera_info_version_ == 0 || !sameIntrinsics(K, camera_info_))
  {
    camera_info_ = K;
    ++camera_info_version_;
  }
}

void FrameIntake::describe(StatusContext& context) const
{
  std::lock_guard<std::mutex> lock(mutex_);
  context.have_joints = !joints_.empty();
  context.joint_messages = joints_.messageCount();
  context.joint_age_s = context.have_joints ? (ros::WallTime::now() - last_joint_time_).toSec() : -1.0;
  context.camera_info_topic = topic_;
  context.camera_info_messages = camera_info_messages_;
}

FrameIntake::Outcome FrameIntake::frameOf(const sensor_msgs::PointCloud2& msg, double stamp_s,
                                          const std::string& cloud_name, CalibrationFrame& frame)
{
  Outcome out;
  std::uint64_t version;
  CameraIntrinsics camera_info;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!frameJointsAt(joints_, active_joints_, stamp_s, rules_, frame, out.problem))
      return out;
    version = camera_info_version_;
    camera_info = camera_info_;
  }
  ScreenedCloud screened;
  try
  {
    screened = screenedCloudFromMsg(msg, min_points_);
  }
  catch (const InputError& e)
  {
    out.problem = std::string("cloud ignored: ") + e.what();
    return out;
  }
  try
  {
    if (version != applied_)
    {
      resolver_.setCameraInfo(camera_info, "camera_info on " + topic_);
      applied_ = version;
    }
    out.intrinsics = resolver_.resolve(*screened.cloud, cloud_name);
  }
  catch (const InputError& e)
  {
    out.problem = e.what();
    out.intrinsics_failed = true;
    return out;
  }
  const std::string summary = out.intrinsics.summary();
  out.intrinsics_changed = summary != last_summary_;
  last_summary_ = summary;
  out.replaced = screened.replaced;
  frame.cloud = out.intrinsics.image ? out.intrinsics.image : screened.cloud;
  return out;
}

std::string FrameIntake::describe(const ResolvedIntrinsics& resolved) const
{
  const bool waiting = resolved.source != IntrinsicsSource::CameraInfo &&
                       resolved.source != IntrinsicsSource::Parameters && !topic_.empty();
  return resolved.summary() + (waiting ? " (no camera_info on " + topic_ + " yet)" : std::string());
}

}  // namespace virtual_sensor_calibration
