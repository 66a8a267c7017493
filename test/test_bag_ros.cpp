// Rostest of `calibrate --bag` (test/bag.test): the simulated cell runs (robot moving between poses and holding
// them, the sim sensor in place of the camera); this test records its clouds, joint states, camera_info and TF
// into a bag with the rosbag API, and beside it writes PCD and joint YAML files of the frames at which the robot
// held still at distinct poses. Then `calibrate --bag` and `calibrate --frame ...` both run, and both must come
// within a few millimetres of the sim sensor's ground truth, the bag no worse than the PCD files.
#include "ros_test_helpers.h"
#include "run_tool.h"
#include "test_util.h"

#include "virtual_sensor_calibration/core/joint_state_buffer.h"
#include "virtual_sensor_calibration/core/result_io.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"
#include "virtual_sensor_calibration/core/session.h"

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <sensor_msgs/CameraInfo.h>
#include <tf2_msgs/TFMessage.h>

#include <cstring>
#include <mutex>
#include <string>
#include <vector>

#ifndef VSC_TOOL_DIR
#error "VSC_TOOL_DIR must be defined (the directory of the built tools)"
#endif

using namespace vsc_test;

namespace
{
tf2_ros::Buffer* g_tf = nullptr;
const std::string kCalibrate = std::string(VSC_TOOL_DIR) + "/calibrate";
const std::string kUrdf = std::string(VSC_SOURCE_DIR) + "/urdf/sia5_cell.urdf";
constexpr std::size_t kFrames = 3;

// Records the cell into a bag, and keeps the still frames at distinct poses as PCD and YAML files.
class Recorder
{
public:
  Recorder(ros::NodeHandle& nh, const std::string& dir, const vsc::RobotModel& model)
      : dir_(dir), active_joints_(model.activeJointNames())
  {
    bag_.open(dir + "/cell.bag", rosbag::bagmode::Write);
    subs_.push_back(nh.subscribe("/kinect2/sd/points", 5, &Recorder::cloud, this));
    subs_.push_back(nh.subscribe("/joint_states", 200, &Recorder::joints, this));
    record<sensor_msgs::CameraInfo>(nh, "/kinect2/sd/camera_info");
    record<tf2_msgs::TFMessage>(nh, "/tf");
    record<tf2_msgs::TFMessage>(nh, "/tf_static");
  }
  void close()
  {
    subs_.clear();
    std::lock_guard<std::mutex> lock(mutex_);
    bag_.close();
  }
  std::size_t framesKept()
  {
    std::lock_guard<std::mutex> lock(mutex_);
    return kept_.size();
  }
  // calibrate's --frame arguments of the kept frames.
  std::vector<std::string> frameArgs()
  {
    std::lock_guard<std::mutex> lock(mutex_);
    std::vector<std::string> args;
    for (std::size_t k = 0; k < kept_.size(); ++k)
    {
      args.push_back("--frame");
      args.push_back(dir_ + "/frame" + std::to_string(k) + ".yaml");
      args.push_back(dir_ + "/frame" + std::to_string(k) + ".pcd");
    }
    return args;
  }

private:
  // Messages that only go into the bag.
  template <typename M>
  void record(ros::NodeHandle& nh, const std::string& topic)
  {
    subs_.push_back(nh.subscribe<M>(topic, 200, [this, topic](const typename M::ConstPtr& msg) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (bag_.isOpen())
        bag_.write(topic, ros::Time::now(), *msg);
    }));
  }

  void joints(const sensor_msgs::JointState::ConstPtr& msg)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!bag_.isOpen())
      return;
    bag_.write("/joint_states", ros::Time::now(), *msg);
    buffer_.add(msg->header.stamp.toSec(), msg->name, msg->position);
  }
  void cloud(const sensor_msgs::PointCloud2::ConstPtr& msg)
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!bag_.isOpen())
      return;
    bag_.write("/kinect2/sd/points", ros::Time::now(), *msg);
    if (kept_.size() >= kFrames)
      return;
    // The same rules as the nodelet and calibrate --bag; joint states after the stamp may still be on their way,
    // so a frame is taken only when the robot held still across the whole window before it.
    vsc::CalibrationFrame frame;
    std::string problem;
    vsc::SessionOptions rules;
    const double stamp = msg->header.stamp.toSec();
    if (!vsc::frameJointsAt(buffer_, active_joints_, stamp, rules, frame, problem) ||
        buffer_.maxVelocity(stamp - 3.0 * rules.velocity_window_s, stamp) > rules.max_joint_velocity ||
        !vsc::distinctPose(kept_, frame.joints, rules.min_pose_change_rad))
      return;
    const auto cloud = vsc::cloudFromMsg(*msg);
    const std::string stem = dir_ + "/frame" + std::to_string(kept_.size());
    pcl::io::savePCDFileBinaryCompressed(stem + ".pcd", *cloud);
    std::vector<std::string> names;
    std::vector<double> positions;
    for (const auto& kv : frame.joints)
      names.push_back(kv.first), positions.push_back(kv.second);
    writeFile(stem + ".yaml", vsc::jointsYaml(names, positions));
    frame.cloud = cloud;
    kept_.push_back(frame);
  }

  std::string dir_;
  std::vector<std::string> active_joints_;
  std::mutex mutex_;
  rosbag::Bag bag_;
  vsc::JointStateBuffer buffer_{60.0, 0.25};
  std::vector<vsc::CalibrationFrame> kept_;
  std::vector<ros::Subscriber> subs_;
};

std::string xyzRpy(const Eigen::Isometry3d& T)
{
  const Eigen::Vector3d t = T.translation(), rpy = vsc::rpyFromRotation(T.linear());
  char buf[200];
  std::snprintf(buf, sizeof(buf), "%.9g %.9g %.9g %.9g %.9g %.9g", t.x(), t.y(), t.z(), rpy.x(), rpy.y(), rpy.z());
  return buf;
}
}  // namespace

// A PointCloud2 of float64 x y z with another field between them and padded rows: the same points; an integer
// field is refused, naming it.
TEST(CloudFromMsg, Float64FieldsOtherFieldsAndPaddedRows)
{
  sensor_msgs::PointCloud2 msg;
  msg.width = 3;
  msg.height = 2;
  auto field = [](const char* name, std::uint32_t offset, std::uint8_t type) {
    sensor_msgs::PointField f;
    f.name = name;
    f.offset = offset;
    f.datatype = type;
    f.count = 1;
    return f;
  };
  msg.fields = {field("x", 0, sensor_msgs::PointField::FLOAT64), field("y", 8, sensor_msgs::PointField::FLOAT64),
                field("rgb", 16, sensor_msgs::PointField::FLOAT32), field("z", 20, sensor_msgs::PointField::FLOAT64)};
  msg.point_step = 28;
  msg.row_step = msg.point_step * msg.width + 4;
  msg.data.assign(static_cast<std::size_t>(msg.row_step) * msg.height, 0xff);
  for (std::uint32_t r = 0; r < msg.height; ++r)
    for (std::uint32_t c = 0; c < msg.width; ++c)
    {
      const double xyz[3] = {0.1 * c, -0.2 * r, 1.5 + 0.01 * (r * msg.width + c)};
      std::uint8_t* p = msg.data.data() + r * msg.row_step + c * msg.point_step;
      std::memcpy(p, &xyz[0], 8);
      std::memcpy(p + 8, &xyz[1], 8);
      std::memcpy(p + 20, &xyz[2], 8);
    }
  const auto cloud = vsc::cloudFromMsg(msg);
  ASSERT_EQ(cloud->width, 3u);
  ASSERT_EQ(cloud->height, 2u);
  for (std::uint32_t r = 0; r < msg.height; ++r)
    for (std::uint32_t c = 0; c < msg.width; ++c)
    {
      const auto& q = (*cloud)[r * msg.width + c];
      EXPECT_FLOAT_EQ(q.x, static_cast<float>(0.1 * c));
      EXPECT_FLOAT_EQ(q.y, static_cast<float>(-0.2 * r));
      EXPECT_FLOAT_EQ(q.z, static_cast<float>(1.5 + 0.01 * (r * msg.width + c)));
    }
  msg.fields[3].datatype = sensor_msgs::PointField::INT32;
  EXPECT_INPUT_ERROR(vsc::cloudFromMsg(msg), "'z'");
  msg.fields[3] = field("z", 24, sensor_msgs::PointField::FLOAT64);  // 24 + 8 > point_step
  EXPECT_THROW(vsc::cloudFromMsg(msg), vsc::InputError);
}
TEST(CalibrateBag, ABagOfTheSimulatedCellCalibratesAsWellAsItsPcdFiles)
{
  ros::NodeHandle nh;
  TempDir dir;
  const auto model = vsc::RobotModel::fromUrdfFile(kUrdf);
  Eigen::Isometry3d T_base_truth, T_camera_cloud, T_base_mount;
  const ros::WallTime tf_deadline = ros::WallTime::now() + ros::WallDuration(20.0);
  while (ros::WallTime::now() < tf_deadline &&
         !(lookup(*g_tf, "base_link", "kinect2_link_ground_truth", T_base_truth) &&
           lookup(*g_tf, "kinect2_link", "kinect2_ir_optical_frame", T_camera_cloud) &&
           lookup(*g_tf, "base_link", "camera_mount", T_base_mount)))
    ros::WallDuration(0.1).sleep();
  ASSERT_TRUE(lookup(*g_tf, "base_link", "kinect2_link_ground_truth", T_base_truth)) << "no ground truth";
  ASSERT_TRUE(lookup(*g_tf, "kinect2_link", "kinect2_ir_optical_frame", T_camera_cloud));
  ASSERT_TRUE(lookup(*g_tf, "base_link", "camera_mount", T_base_mount));

  Recorder recorder(nh, dir.path(), *model);
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(60.0);
  while (ros::ok() && recorder.framesKept() < kFrames && ros::WallTime::now() < deadline)
    ros::WallDuration(0.2).sleep();
  ros::WallDuration(1.0).sleep();  // the joint states just after the last frame
  recorder.close();
  ASSERT_EQ(recorder.framesKept(), kFrames) << "the cell did not show " << kFrames << " still poses in 60 s";

  // From the bag: the guess from its TF (camera_mount is the nominal pose of kinect2_link), the result for
  // kinect2_link through the bag's camera frames.
  const RunResult bag = run(kCalibrate, {"--urdf", kUrdf, "--bag", dir.file("cell.bag"), "--frames", std::to_string(kFrames),
                                         "--initial-frame", "camera_mount", "--camera-frame", "kinect2_link",
                                         "--output", dir.file("bag_result.yaml")},
                            120.0);
  ASSERT_EQ(bag.code, 0) << bag;
  EXPECT_NE(bag.err.find("frame 3 of 3"), std::string::npos) << "progress per kept frame\n" << bag;
  EXPECT_NE(bag.err.find("from camera_info on /kinect2/sd/camera_info"), std::string::npos) << bag;
  const vsc::ResultRecord from_bag = vsc::readResultYaml(dir.file("bag_result.yaml"));
  EXPECT_EQ(from_bag.child_frame, "kinect2_link");
  const PoseError e_bag = poseError(from_bag.T_parent_child, T_base_truth);

  // From the PCD files of the same kind of frames, from the same guess.
  std::vector<std::string> args = {"--urdf", kUrdf, "--initial", xyzRpy(T_base_mount * T_camera_cloud),
                                   "--output", dir.file("pcd_result.yaml"), "--child-frame", "kinect2_ir_optical_frame"};
  for (const auto& a : recorder.frameArgs())
    args.push_back(a);
  const RunResult pcd = run(kCalibrate, args, 120.0);
  ASSERT_EQ(pcd.code, 0) << pcd;
  const vsc::ResultRecord from_pcd = vsc::readResultYaml(dir.file("pcd_result.yaml"));
  const PoseError e_pcd = poseError(from_pcd.T_parent_child * T_camera_cloud.inverse(), T_base_truth);

  std::cout << "[bag] calibrate --bag: " << e_bag.translation_m * 1e3 << " mm, " << e_bag.rotation_deg
            << " deg; calibrate on the PCD files: " << e_pcd.translation_m * 1e3 << " mm, " << e_pcd.rotation_deg
            << " deg\n";
  EXPECT_LT(e_bag.translation_m, 0.003);
  EXPECT_LT(e_bag.rotation_deg, 0.15);
  EXPECT_LT(e_pcd.translation_m, 0.003);
  EXPECT_LT(e_pcd.rotation_deg, 0.15);
  EXPECT_LT(e_bag.translation_m, e_pcd.translation_m + 0.001) << "the bag calibrates worse than its PCD files";
  EXPECT_LT(e_bag.rotation_deg, e_pcd.rotation_deg + 0.05) << "the bag calibrates worse than its PCD files";
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_bag_ros");
  ros::NodeHandle nh;
  ros::AsyncSpinner spinner(3);
  spinner.start();
  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer);
  g_tf = &buffer;
  const int result = RUN_ALL_TESTS();
  spinner.stop();
  return result;
}
