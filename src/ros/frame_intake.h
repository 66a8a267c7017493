// From the calibration nodelet's messages to the session's frames (what bag_frames does for `calibrate --bag`):
//   - the joint states, a 5 s history merged per joint; a cloud's joints are those at its stamp, used only while
//     the robot holds still there (the session's rules, frameJointsAt);
//   - the cloud's points, screened (infinite and huge coordinates become NaN before any search);
//   - the intrinsics (docs/REFERENCE.md, "Intrinsics"): the latest camera_info message, else the ~image_width ...
//     ~cy parameters, else a fit of the organized cloud itself, else the Kinect V2 defaults.
// Messages come in on the subscribers' thread, clouds are taken on the worker's.
#pragma once

#include "calibration_status.h"

#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/joint_state_buffer.h"
#include "virtual_sensor_calibration/core/session.h"

#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/PointCloud2.h>

#include <cstddef>
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
class FrameIntake
{
public:
  FrameIntake(std::vector<std::string> active_joints, const SessionOptions& rules, double joint_hold_s,
              std::size_t min_points);

  /// Before any message: the subscribed camera_info topic's name, for messages.
  void setCameraInfoTopic(const std::string& topic) { topic_ = topic; }
  void setNominal(const CameraIntrinsics& intrinsics, const std::string& origin);
  /// Where the intrinsics will come from, for the start-up log.
  std::string plan() const;

  /// Any thread. False, with the reason in `error`, for a message that does not fit the history.
  bool addJointState(const sensor_msgs::JointState& msg, std::string& error);
  /// Any thread. Throws InputError naming the topic on an uncalibrated or malformed message.
  void addCameraInfo(const sensor_msgs::CameraInfo& msg);
  /// Any thread: the joint states' and camera_info's figures of the diagnostics.
  void describe(StatusContext& context) const;

  struct Outcome
  {
    std::string problem;  ///< empty: the frame is usable
    bool intrinsics_failed = false;  ///< the problem is that no intrinsics fit the cloud (the diagnostics' ERROR)
    ResolvedIntrinsics intrinsics;
    bool intrinsics_changed = false;  ///< the summary differs from the last cloud's
    std::size_t replaced = 0;  ///< points left out as infinite or huge
  };
  /// The worker's thread: `frame` from the cloud `msg` taken at `stamp_s` (named `cloud_name` in messages).
  Outcome frameOf(const sensor_msgs::PointCloud2& msg, double stamp_s, const std::string& cloud_name,
                  CalibrationFrame& frame);
  /// The intrinsics in use, for the log; when fitted while camera_info is expected, it says so.
  std::string describe(const ResolvedIntrinsics& resolved) const;

private:
  std::vector<std::string> active_joints_;
  SessionOptions rules_;
  std::size_t min_points_;
  std::string topic_;
  mutable std::mutex mutex_;  ///< joints_ and the latest camera_info
  JointStateBuffer joints_;
  ros::WallTime last_joint_time_;
  CameraIntrinsics camera_info_;
  std::uint64_t camera_info_version_ = 0;  ///< counts changes of camera_info_
  std::size_t camera_info_messages_ = 0;
  // The worker's own.
  IntrinsicsResolver resolver_;
  std::uint64_t applied_ = 0;  ///< camera_info_version_ given to the resolver
  std::string last_summary_, nominal_;
};

}  // namespace virtual_sensor_calibration
