// The camera's frames for the calibration nodelet (docs/REFERENCE.md, "Frames"), looked up in TF on the first cloud:
//   - the camera's own chain camera_frame -> cloud frame (the driver's or a URDF's static transforms), so that the
//     published transform is base_frame -> camera_frame; without it, base_frame -> cloud frame is published;
//   - the initial guess of the cloud frame in the base frame: ~initial_pose, or the TF frame ~initial_frame at the
//     guessed pose of camera_frame.
// Then it publishes the estimate: a static transform in once mode, a transform at ~rate in continuous mode.
#pragma once

#include <Eigen/Geometry>
#include <ros/node_handle.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <tf2_ros/transform_broadcaster.h>
#include <tf2_ros/transform_listener.h>

#include <memory>
#include <mutex>
#include <string>

namespace virtual_sensor_calibration
{
struct CameraFrameRequest
{
  std::string base_frame, camera_frame;
  std::string cloud_frame;    ///< the clouds' frame; empty: the first cloud's
  std::string initial_frame;  ///< empty: T_base_cloud_initial is the guess
  Eigen::Isometry3d T_base_cloud_initial = Eigen::Isometry3d::Identity();
  double timeout_s = 2.0;  ///< how long to wait for each transform
};

struct CameraFrames
{
  std::string cloud_frame;
  std::string child_frame;  ///< the frame whose transform from the base frame is published; empty: not known yet
  Eigen::Isometry3d T_camera_cloud = Eigen::Isometry3d::Identity();  ///< child_frame -> cloud frame
  Eigen::Isometry3d T_base_cloud_initial = Eigen::Isometry3d::Identity();
};

class CameraFrameTracker
{
public:
  CameraFrameTracker(ros::NodeHandle& nh, const CameraFrameRequest& request, bool static_transform,
                     const std::string& logger, const std::string& log_prefix);

  /// The worker's thread. True when `cloud_frame` is the clouds' frame and their frames are known; looks them up
  /// on the first cloud (`resolved_now`). False with the reason in `problem` for a cloud of another frame, or while
  /// a transform the request needs is not in TF (try again with a later cloud).
  bool ready(const std::string& cloud_frame, bool& resolved_now, std::string& problem);
  /// Any thread.
  CameraFrames frames() const;
  /// Publishes base_frame -> child_frame for the estimate T_base_cloud; nothing before the frames are known.
  void publish(const Eigen::Isometry3d& T_base_cloud, const ros::Time& stamp);

private:
  bool resolve(const std::string& cloud_frame, std::string& problem);

  CameraFrameRequest request_;
  std::string logger_, prefix_;
  tf2_ros::Buffer buffer_;
  tf2_ros::TransformListener listener_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> broadcaster_;
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> static_broadcaster_;
  mutable std::mutex mutex_;  ///< frames_
  CameraFrames frames_;
};

}  // namespace virtual_sensor_calibration
