#include "bag_frames.h"

#include "virtual_sensor_calibration/core/frame_io.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/PointCloud2.h>
#include <tf2/buffer_core.h>
#include <tf2/exceptions.h>
#include <tf2_msgs/TFMessage.h>

#include <cstdio>

namespace virtual_sensor_calibration
{
namespace tools
{
namespace
{
std::string cameraInfoBeside(const std::string& cloud_topic)
{
  const auto slash = cloud_topic.rfind('/');
  return (slash == std::string::npos ? std::string() : cloud_topic.substr(0, slash)) + "/camera_info";
}
}  // namespace

BagFrames readBagFrames(const BagOptions& o, const RobotModel& model, std::ostream& progress)
{
  const std::string bag_name = "bag '" + o.path + "'";
  const std::string info_topic = o.camera_info_topic.empty() ? cameraInfoBeside(o.cloud_topic) : o.camera_info_topic;
  rosbag::Bag bag;
  try
  {
    bag.open(o.path, rosbag::bagmode::Read);
  }
  catch (const std::exception& e)
  {
    throw InputError(bag_name + ": cannot be read (" + e.what() + ")");
  }
  BagFrames out;
  try
  {
    // Pass 1: what is small (joint states, camera_info, TF), all of it, so that every cloud finds its joints.
    rosbag::View whole(bag);
    const double duration_s = (whole.getEndTime() - whole.getBeginTime()).toSec();
    JointStateBuffer joints(duration_s + 10.0, 0.25);
    tf2::BufferCore tf(ros::Duration(duration_s + 10.0));
    std::size_t bad_joint_messages = 0;
    std::string joint_error;
    for (const rosbag::MessageInstance& m : rosbag::View(bag, rosbag::TopicQuery({o.joint_topic, info_topic, o.tf_topic, o.tf_static_topic})))
    {
      if (m.getTopic() == o.joint_topic)
      {
        const auto js = m.instantiate<sensor_msgs::JointState>();
        if (!js)
          throw InputError(bag_name + ": topic " + o.joint_topic + " holds " + m.getDataType() + ", not sensor_msgs/JointState");
        const double stamp = js->header.stamp.isZero() ? m.getTime().toSec() : js->header.stamp.toSec();
        if (joints.add(stamp, js->name, js->position, &joint_error))
          ++out.joint_messages;
        else
          ++bad_joint_messages;
      }
      else if (m.getTopic() == info_topic)
      {
        if (const auto info = m.instantiate<sensor_msgs::CameraInfo>())
        {
          out.camera_info = intrinsicsFromCameraInfo(*info, "camera_info on " + info_topic + " in " + bag_name);
          out.camera_info_origin = "camera_info on " + info_topic + " in " + bag_name;
        }
      }
      else if (const auto tfm = m.instantiate<tf2_msgs::TFMessage>())  // o.tf_topic or o.tf_static_topic
      {
        for (const auto& t : tfm->transforms)
        {
          try
          {
            tf.setTransform(t, "bag", m.getTopic() == o.tf_static_topic);
          }
          catch (const tf2::TransformException&)
          {
          }
        }
      }
    }
    if (out.joint_messages == 0)
      throw InputError(bag_name + ": no usable joint state on " + o.joint_topic +
                       (bad_joint_messages ? " (" + std::to_string(bad_joint_messages) + " refused: " + joint_error + ")" : ""));
    progress << "calibrate: " << bag_name << ": " << out.joint_messages << " joint states"
             << (out.camera_info ? ", camera_info on " + info_topic : ", no camera_info on " + info_topic) << "\n";

    // Pass 2: the clouds, in time order, until enough still frames at distinct poses are kept.
    for (const rosbag::MessageInstance& m : rosbag::View(bag, rosbag::TopicQuery(o.cloud_topic)))
    {
      const auto msg = m.instantiate<sensor_msgs::PointCloud2>();
      if (!msg)
        throw InputError(bag_name + ": topic " + o.cloud_topic + " holds " + m.getDataType() + ", not sensor_msgs/PointCloud2");
      ++out.clouds;
      if (out.cloud_frame.empty())
        out.cloud_frame = msg->header.frame_id;
      const double stamp = msg->header.stamp.isZero() ? m.getTime().toSec() : msg->header.stamp.toSec();
      CalibrationFrame frame;
      std::string problem;
      if (!frameJointsAt(joints, model.activeJointNames(), stamp, o.rules, frame, problem))
      {
        ++out.moving;
        continue;
      }
      if (!distinctPose(out.frames, frame.joints, o.rules.min_pose_change_rad))
      {
        ++out.same_pose;
        continue;
      }
      pcl::PointCloud<pcl::PointXYZ>::Ptr cloud;
      try
      {
        cloud = cloudFromMsg(*msg);
      }
      catch (const InputError& e)
      {
        throw InputError(bag_name + ": cloud " + std::to_string(out.clouds) + " on " + o.cloud_topic + ": " + e.what());
      }
      const ScreenedCloud screened = screenCloud(cloud);
      if (screened.usable < 100)
      {
        ++out.unusable;
        continue;
      }
      frame.cloud = screened.cloud;
      out.frames.push_back(frame);
      out.stamps_s.push_back(stamp);
      char line[160];
      std::snprintf(line, sizeof(line), "calibrate: frame %zu of %d: cloud %zu at %.2f s into the bag, robot %s\n",
                    out.frames.size(), o.max_frames, out.clouds, stamp - whole.getBeginTime().toSec(),
                    frame.joint_velocities.empty() ? "still" : "moving (its joint velocities kept)");
      progress << line;
      if (static_cast<int>(out.frames.size()) >= o.max_frames)
        break;
    }
    if (out.clouds == 0)
      throw InputError(bag_name + ": no cloud on " + o.cloud_topic);
    if (out.frames.empty())
      throw InputError(bag_name + ": none of its " + std::to_string(out.clouds) + " clouds on " + o.cloud_topic +
                       " was taken while the robot held still (" + std::to_string(out.moving) + " while it moved)");

    // The camera's own chain and the guess, from TF as the nodelet takes them.
    Eigen::Isometry3d T_camera_cloud = Eigen::Isometry3d::Identity();
    if (!o.camera_frame.empty() && o.camera_frame != out.cloud_frame)
    {
      try
      {
        T_camera_cloud = eigenFromTransform(tf.lookupTransform(o.camera_frame, out.cloud_frame, ros::Time(0)).transform);
        out.T_camera_cloud = T_camera_cloud;
      }
      catch (const tf2::TransformException& e)
      {
        throw InputError(bag_name + ": no TF " + o.camera_frame + " -> " + out.cloud_frame + " (--camera-frame): " + e.what());
      }
    }
    if (!o.initial_frame.empty())
    {
      try
      {
        const Eigen::Isometry3d T_base_initial =
            eigenFromTransform(tf.lookupTransform(o.base_frame, o.initial_frame, ros::Time(0)).transform);
        out.T_base_cloud_initial = T_base_initial * T_camera_cloud;
      }
      catch (const tf2::TransformException& e)
      {
        throw InputError(bag_name + ": no TF " + o.base_frame + " -> " + o.initial_frame + " (--initial-frame): " + e.what());
      }
    }
  }
  catch (const InputError&)
  {
    throw;
  }
  catch (const std::exception& e)  // rosbag's and the message types' own errors on a damaged bag
  {
    throw InputError(bag_name + ": " + e.what());
  }
  progress << "calibrate: " << bag_name << ": " << out.clouds << " clouds read, " << out.frames.size()
           << " kept (robot still at a distinct pose), " << out.moving << " while the robot moved, " << out.same_pose
           << " at a pose already kept\n";
  return out;
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
