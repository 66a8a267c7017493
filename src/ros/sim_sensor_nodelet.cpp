// A simulated Kinect V2 in the SIA5 cell, in place of the camera and kinect2_bridge.
//
// Frames: ~ground_truth_pose is T_base_camera of the camera body (~camera_frame, kinect2_link) in the
// robot's base frame. The cloud is rendered in ~frame_id (kinect2_ir_optical_frame), which sits at
// ~camera_to_cloud_pose in the body frame. Like kinect2_bridge with publish_tf:=true, the nodelet can
// publish the camera's own static frames (camera_frame -> rgb_frame -> frame_id); it never publishes
// base -> camera_frame, which is the calibration's job. The ground truth goes out as the static TF
// base -> ~ground_truth_frame and as the latched ~ground_truth (geometry_msgs/PoseStamped), both of
// the camera body.
//
// Moving the camera while running (a knock): publish a geometry_msgs/Pose on ~set_ground_truth, or
// change ~ground_truth_pose and call ~reload (std_srvs/Trigger).
//
// Rendering runs on its own thread, at ~rate, with the robot at the newest /joint_states; each cloud
// carries the stamp of the joint state it was rendered at, and goes out with a matching camera_info
// (kinect2/sd/camera_info, like kinect2_bridge) unless ~publish_camera_info is false. With ~replay_frames
// N > 0, while the robot and the camera stay put, the last N rendered clouds are published again in turn with
// fresh stamps instead of new renders: a full-rate source on a machine too slow to render 30 noisy clouds a
// second.

#include "virtual_sensor_calibration/sim/kinect_simulator.h"
#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/joint_state_buffer.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/PoseStamped.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/JointState.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include <chrono>
#include <memory>
#include <mutex>
#include <thread>

namespace virtual_sensor_calibration
{
namespace
{
const char* kLogger = "sim_sensor";
}

class SimSensorNodelet : public nodelet::Nodelet
{
public:
  ~SimSensorNodelet() override;

private:
  void onInit() override;
  void jointCallback(const sensor_msgs::JointState::ConstPtr& msg);
  void setGroundTruthCallback(const geometry_msgs::Pose::ConstPtr& msg);
  bool reloadService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res);
  void setGroundTruth(const Eigen::Isometry3d& T_base_camera, const std::string& why);
  void renderLoop();

  std::string base_frame_, camera_frame_, rgb_frame_, frame_id_, ground_truth_frame_;
  double rate_hz_ = 10.0;
  int replay_frames_ = 0;
  bool publish_camera_info_ = true;
  Eigen::Isometry3d T_camera_cloud_ = Eigen::Isometry3d::Identity();
  std::shared_ptr<RobotModel> model_;
  std::unique_ptr<KinectSimulator> simulator_;

  ros::Publisher cloud_pub_, camera_info_pub_, ground_truth_pub_;
  ros::Subscriber joint_sub_, set_ground_truth_sub_;
  ros::ServiceServer reload_srv_;
  std::unique_ptr<tf2_ros::StaticTransformBroadcaster> static_broadcaster_;

  std::mutex mutex_;
  Eigen::Isometry3d T_base_camera_ = Eigen::Isometry3d::Identity();
  JointStateBuffer joints_{3.0, 1e9};
  bool stop_ = false;
  std::thread thread_;
};

SimSensorNodelet::~SimSensorNodelet()
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  if (thread_.joinable())
    thread_.join();
}

void SimSensorNodelet::onInit()
{
  installRosLogSink();
  ros::NodeHandle& nh = getNodeHandle();
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  const std::string L = kLogger;
  CellSettings cell;
  KinectNoiseSettings noise;
  std::string urdf_param;
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  try
  {
    ROS_INFO_NAMED(kLogger, "[%s] parameters in force:", getName().c_str());
    urdf_param = readStringParam(pnh, "robot_description", "robot_description", L);
    base_frame_ = readStringParam(pnh, "base_frame", "", L);
    camera_frame_ = readStringParam(pnh, "camera_frame", "kinect2_link", L);
    rgb_frame_ = readStringParam(pnh, "rgb_frame", "kinect2_rgb_optical_frame", L);
    frame_id_ = readStringParam(pnh, "frame_id", "kinect2_ir_optical_frame", L);
    ground_truth_frame_ = readStringParam(pnh, "ground_truth_frame", camera_frame_ + "_ground_truth", L);
    rate_hz_ = readDoubleParam(pnh, "rate", 10.0, 0.1, 100.0, "Hz", L);
    replay_frames_ = readIntParam(pnh, "replay_frames", 0, 0, 100, "clouds", L);
    if (!readPoseParam(pnh, "ground_truth_pose", T_base_camera))
      T_base_camera = poseFromXyzRpy(Eigen::Vector3d(1.02, 0.30, 0.36), Eigen::Vector3d(0.0, 0.175, M_PI));
    ROS_INFO_NAMED(kLogger, "ground_truth_pose = %s (%s in the base frame)", describePose(T_base_camera).c_str(),
                   camera_frame_.c_str());
    // Kinect V2 nominal: the optical rotation, then the IR camera about 5 cm beside the colour camera.
    const Eigen::Isometry3d T_camera_rgb = poseFromXyzRpy(Eigen::Vector3d::Zero(), Eigen::Vector3d(-M_PI / 2, 0.0, -M_PI / 2));
    const Eigen::Isometry3d T_rgb_ir = poseFromXyzRpy(Eigen::Vector3d(-0.052, 0.0, 0.0), Eigen::Vector3d::Zero());
    T_camera_cloud_ = T_camera_rgb * T_rgb_ir;
    // A custom placement of the cloud frame replaces the nominal chain: camera_frame -> frame_id directly.
    if (readPoseParam(pnh, "camera_to_cloud_pose", T_camera_cloud_))
      rgb_frame_.clear();
    ROS_INFO_NAMED(kLogger, "camera_to_cloud_pose = %s", describePose(T_camera_cloud_).c_str());
    const bool publish_camera_tf = readBoolParam(pnh, "publish_camera_tf", true, L);
    publish_camera_info_ = readBoolParam(pnh, "publish_camera_info", true, L);
    noise.enabled = readBoolParam(pnh, "noise", true, L);
    cell.table = readBoolParam(pnh, "table", true, L);
    cell.floor = readBoolParam(pnh, "floor", true, L);
    cell.wall = readBoolParam(pnh, "wall", true, L);
    cell.clutter_boxes = readIntParam(pnh, "clutter_boxes", cell.clutter_boxes, 0, 100, "boxes", L);

    model_ = loadRobotModelParam(nh, urdf_param, base_frame_);
    base_frame_ = model_->baseFrame();
    simulator_.reset(new KinectSimulator(*model_, cell, noise));

    static_broadcaster_.reset(new tf2_ros::StaticTransformBroadcaster);
    if (publish_camera_tf)
    {
      std::vector<geometry_msgs::TransformStamped> frames;
      const ros::Time now = ros::Time::now();
      if (rgb_frame_.empty())
        frames.push_back(stampedTransform(T_camera_cloud_, camera_frame_, frame_id_, now));
      else
      {
        frames.push_back(stampedTransform(T_camera_rgb, camera_frame_, rgb_frame_, now));
        frames.push_back(stampedTransform(T_rgb_ir, rgb_frame_, frame_id_, now));
      }
      static_broadcaster_->sendTransform(frames);
    }
  }
  catch (const std::exception& e)
  {
    ROS_FATAL_NAMED(kLogger, "[%s] not started: %s", getName().c_str(), e.what());
    throw;
  }

  cloud_pub_ = nh.advertise<sensor_msgs::PointCloud2>("kinect2/sd/points", 2);
  if (publish_camera_info_)
    camera_info_pub_ = nh.advertise<sensor_msgs::CameraInfo>("kinect2/sd/camera_info", 2);
  ground_truth_pub_ = pnh.advertise<geometry_msgs::PoseStamped>("ground_truth", 1, true);
  setGroundTruth(T_base_camera, "start");
  joint_sub_ = nh.subscribe("joint_states", 100, &SimSensorNodelet::jointCallback, this);
  set_ground_truth_sub_ = pnh.subscribe("set_ground_truth", 1, &SimSensorNodelet::setGroundTruthCallback, this);
  reload_srv_ = pnh.advertiseService("reload", &SimSensorNodelet::reloadService, this);
  thread_ = std::thread(&SimSensorNodelet::renderLoop, this);
  ROS_INFO_NAMED(kLogger, "[%s] rendering %s in %s at %.1f Hz", getName().c_str(), cloud_pub_.getTopic().c_str(),
                 frame_id_.c_str(), rate_hz_);
}

void SimSensorNodelet::jointCallback(const sensor_msgs::JointState::ConstPtr& msg)
{
  std::string error;
  std::lock_guard<std::mutex> lock(mutex_);
  const double stamp = msg->header.stamp.isZero() ? ros::Time::now().toSec() : msg->header.stamp.toSec();
  if (!joints_.add(stamp, msg->name, msg->position, &error))
    ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] joint state ignored: %s", getName().c_str(), error.c_str());
}

void SimSensorNodelet::setGroundTruthCallback(const geometry_msgs::Pose::ConstPtr& msg)
{
  try
  {
    setGroundTruth(eigenFromPose(*msg), "~set_ground_truth");
  }
  catch (const InputError& e)
  {
    ROS_WARN_NAMED(kLogger, "[%s] ~set_ground_truth ignored: %s", getName().c_str(), e.what());
  }
}

bool SimSensorNodelet::reloadService(std_srvs::Trigger::Request&, std_srvs::Trigger::Response& res)
{
  try
  {
    Eigen::Isometry3d T;
    if (!readPoseParam(getPrivateNodeHandle(), "ground_truth_pose", T))
      throw InputError("~ground_truth_pose is not set");
    setGroundTruth(T, "~reload");
    res.success = true;
    res.message = "ground truth " + describePose(T);
  }
  catch (const InputError& e)
  {
    res.success = false;
    res.message = e.what();
  }
  return true;
}

void SimSensorNodelet::setGroundTruth(const Eigen::Isometry3d& T_base_camera, const std::string& why)
{
  {
    std::lock_guard<std::mutex> lock(mutex_);
    T_base_camera_ = T_base_camera;
  }
  const ros::Time now = ros::Time::now();
  if (!ground_truth_frame_.empty())
    static_broadcaster_->sendTransform(stampedTransform(T_base_camera, base_frame_, ground_truth_frame_, now));
  geometry_msgs::PoseStamped pose;
  pose.header.stamp = now;
  pose.header.frame_id = base_frame_;
  pose.pose = poseFromEigen(T_base_camera);
  ground_truth_pub_.publish(pose);
  ROS_INFO_NAMED(kLogger, "[%s] ground truth of %s (%s): %s", getName().c_str(), camera_frame_.c_str(), why.c_str(),
                 describePose(T_base_camera).c_str());
}

void SimSensorNodelet::renderLoop()
{
  using Clock = std::chrono::steady_clock;
  const auto period = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate_hz_));
  auto next = Clock::now();
  unsigned seed = 1;
  // Clouds rendered for the current joints and camera pose, replayed once there are replay_frames_ of them.
  std::vector<sensor_msgs::PointCloud2::ConstPtr> replay;
  JointPositions replay_joints;
  Eigen::Isometry3d replay_T = Eigen::Isometry3d::Identity();
  std::size_t replay_next = 0;
  while (true)
  {
    next += period;
    JointPositions joints;
    Eigen::Isometry3d T_base_camera;
    std::string error;
    double stamp_s = 0.0;
    bool ok;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stop_)
        return;
      T_base_camera = T_base_camera_;
      stamp_s = joints_.newestStamp();
      ok = joints_.lookup(stamp_s, joints, model_->activeJointNames(), &error);
    }
    if (!ok)
      ROS_WARN_THROTTLE_NAMED(5.0, kLogger, "[%s] not rendering: %s", getName().c_str(), error.c_str());
    else if (cloud_pub_.getNumSubscribers() > 0)
    {
      try
      {
        const bool unmoved = replay_frames_ > 0 && joints == replay_joints && T_base_camera.isApprox(replay_T, 1e-12);
        if (!unmoved)
        {
          replay.clear();
          replay_joints = joints;
          replay_T = T_base_camera;
        }
        // Published as shared pointers: subscribers in the same manager get them without a copy.
        sensor_msgs::PointCloud2::Ptr msg;
        if (unmoved && static_cast<int>(replay.size()) >= replay_frames_)
        {
          msg.reset(new sensor_msgs::PointCloud2(*replay[replay_next++ % replay.size()]));
          msg->header.stamp = ros::Time(stamp_s);
        }
        else
        {
          const SimulatedFrame frame = simulator_->render(joints, T_base_camera * T_camera_cloud_, seed++);
          msg.reset(new sensor_msgs::PointCloud2(cloudToMsg(*frame.cloud, frame_id_, ros::Time(stamp_s))));
          if (replay_frames_ > 0)
            replay.push_back(msg);
        }
        if (publish_camera_info_)
          camera_info_pub_.publish(cameraInfoFromIntrinsics(simulator_->intrinsics(), frame_id_, msg->header.stamp));
        cloud_pub_.publish(msg);
      }
      catch (const std::exception& e)
      {
        ROS_ERROR_THROTTLE_NAMED(5.0, kLogger, "[%s] render failed: %s", getName().c_str(), e.what());
      }
    }
    // Sleep in short steps so unloading the nodelet never waits for a whole period.
    while (Clock::now() < next)
    {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (stop_)
          return;
      }
      std::this_thread::sleep_for(std::min<Clock::duration>(next - Clock::now(), std::chrono::milliseconds(20)));
    }
    if (Clock::now() - next > 5 * period)
      next = Clock::now();  // fell far behind (slow machine): do not try to catch up
  }
}

}  // namespace virtual_sensor_calibration

PLUGINLIB_EXPORT_CLASS(virtual_sensor_calibration::SimSensorNodelet, nodelet::Nodelet)
