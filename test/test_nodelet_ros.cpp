// Rostest of the calibration nodelet against a real master (test/nodelet.test):
//   /fixture   in a manager, once mode: the stored PCD fixtures played as messages converge to the truth;
//   /nojoints  standalone: clouds but no joint states; diagnostics say so and the TF stays at the guess;
//   /robust    in the same manager: malformed and hostile input is survived and reported;
//   /notf      ~initial_frame without the camera's own TF: reported, and nothing is published;
//   /late      once mode whose first cloud comes after collect_timeout: the timeout counts from that cloud;
//   /caminfo   continuous mode: intrinsics fitted until a camera_info comes, then the camera_info's; one of
//              another size than the clouds is reported and the clouds are not used;
//   /badcloud  in the same manager, far off: clouds with infinite and huge coordinates, a wrong point step and
//              zero size are reported one by one, and neither the nodelet nor the manager dies.
// Each instance has its own camera frames (fixA_*, nj_*, rob_*, ...), published here as static TF.
#include "ros_test_helpers.h"

#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <gtest/gtest.h>
#include <sensor_msgs/CameraInfo.h>
#include <std_srvs/Trigger.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include <atomic>
#include <cmath>
#include <thread>

using namespace vsc_test;

namespace
{
tf2_ros::Buffer* g_tf = nullptr;
DiagnosticsWatcher* g_diag = nullptr;

struct FixtureSet
{
  std::vector<sensor_msgs::PointCloud2> clouds;
  std::vector<vsc::JointPositions> joints;
  Eigen::Isometry3d T_base_cloud_truth;
};

FixtureSet loadMulti(const std::string& frame)
{
  FixtureSet set;
  for (int k = 0; k < 3; ++k)
  {
    const std::string base = dataDir() + "multi_" + std::to_string(k);
    set.clouds.push_back(toMsg(*vsc::loadCloudPcd(base + ".pcd"), frame));
    set.joints.push_back(vsc::loadJointsYaml(base + ".yaml"));
  }
  set.T_base_cloud_truth = readTruth(dataDir() + "multi_truth.yaml");
  return set;
}

// How far the published `camera_link` (its cloud frame, testCameraToCloud) is from the truth, once it is within 3 mm and
// 0.2 deg of it, or when `timeout_s` has passed.
PoseError waitForTruth(const std::string& camera_link, const Eigen::Isometry3d& T_base_cloud_truth, double timeout_s)
{
  const Eigen::Isometry3d T_camera_cloud = testCameraToCloud();
  PoseError error{1e9, 1e9};
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (ros::WallTime::now() < deadline && (error.translation_m > 0.003 || error.rotation_deg > 0.2))
  {
    Eigen::Isometry3d T;
    if (lookup(*g_tf, "base_link", camera_link, T))
      error = poseError(T * T_camera_cloud, T_base_cloud_truth);
    ros::WallDuration(0.2).sleep();
  }
  return error;
}

// The guess for the /fixture instance: the truth moved 4 cm and turned 4 deg.
Eigen::Isometry3d fixtureGuess(const Eigen::Isometry3d& T_base_cloud_truth)
{
  const Eigen::Vector3d axis = Eigen::Vector3d(0.4, -0.7, 0.6).normalized();
  Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
  delta.linear() = Eigen::AngleAxisd(4.0 * vsc::kDegToRad, axis).toRotationMatrix();
  Eigen::Isometry3d T = T_base_cloud_truth * delta;
  T.translation() += 0.04 * Eigen::Vector3d(0.6, 0.0, -0.8);
  return T;
}

const Eigen::Isometry3d kNoJointsGuess = vsc::parseXyzRpy("1.5 0.6 0.9 -1.9 0 2.0", "nojoints guess");
const Eigen::Isometry3d kRobustGuess = vsc::parseXyzRpy("1.56 0.66 0.94 -1.93 0 2.0", "robust guess");

bool waitForServices(const std::vector<std::string>& names, double timeout_s)
{
  for (const auto& n : names)
    if (!ros::service::waitForService(n, ros::Duration(timeout_s)))
      return false;
  return true;
}

// Publishes joint states at 20 Hz and clouds at 2 Hz on a background thread until stopped.
class Player
{
public:
  using JointFn = std::function<sensor_msgs::JointState(double t)>;
  using CloudFn = std::function<const sensor_msgs::PointCloud2*(double t)>;
  Player(ros::NodeHandle& nh, const std::string& ns) : nh_(nh)
  {
    joint_pub_ = nh_.advertise<sensor_msgs::JointState>(ns + "/joint_states", 50);
    cloud_pub_ = nh_.advertise<sensor_msgs::PointCloud2>(ns + "/points", 2);
  }
  ~Player() { stop(); }
  void start(JointFn joints, CloudFn clouds)
  {
    stop();
    running_ = true;
    thread_ = std::thread([this, joints, clouds] {
      const ros::WallTime t0 = ros::WallTime::now();
      int tick = 0;
      while (running_ && ros::ok())
      {
        const double t = (ros::WallTime::now() - t0).toSec();
        const ros::Time now = ros::Time::now();
        if (joints)
        {
          sensor_msgs::JointState js = joints(t);
          js.header.stamp = now;
          if (!js.name.empty() || !js.position.empty())
            joint_pub_.publish(js);
        }
        if (clouds && tick % 10 == 5)
        {
          if (const sensor_msgs::PointCloud2* c = clouds(t))
          {
            sensor_msgs::PointCloud2 msg = *c;
            msg.header.stamp = now;
            cloud_pub_.publish(msg);
          }
        }
        ++tick;
        ros::WallDuration(0.05).sleep();
      }
    });
  }
  void stop()
  {
    running_ = false;
    if (thread_.joinable())
      thread_.join();
  }

private:
  ros::NodeHandle& nh_;
  ros::Publisher joint_pub_, cloud_pub_;
  std::atomic<bool> running_{false};
  std::thread thread_;
};
}  // namespace

TEST(CalibrationNodelet, LoadsInManagerAndStandalone)
{
  EXPECT_TRUE(waitForServices({"/fixture/calibration/calibrate", "/fixture/calibration/save"}, 30.0))
      << "the nodelet in the manager did not come up";
  EXPECT_TRUE(waitForServices({"/nojoints/calibration/calibrate", "/nojoints/calibration/reset"}, 30.0))
      << "the standalone nodelet did not come up";
  EXPECT_TRUE(waitForServices({"/robust/calibration/reset"}, 30.0));
}

TEST(CalibrationNodelet, FixtureFramesGiveGroundTruth)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/fixture/calibration/calibrate"}, 30.0));
  const FixtureSet set = loadMulti("fixA_ir");
  Player player(nh, "/fixture");
  ros::WallDuration(1.0).sleep();  // let the subscriptions connect
  // The robot holds each fixture pose for 1.5 s; the clouds of that pose are published during the hold.
  auto pose_at = [](double t) { return static_cast<std::size_t>(t / 1.5) % 3; };
  const ros::WallTime start = ros::WallTime::now();
  player.start([&](double t) { return jointMsg(set.joints[pose_at(t)]); },
               [&](double t) {
                 const double in = std::fmod(t, 1.5);
                 return in > 0.4 ? &set.clouds[pose_at(t)] : nullptr;
               });
  const Eigen::Isometry3d T_camera_cloud = testCameraToCloud();
  PoseError error{1e9, 1e9};
  bool within = false;
  while (ros::ok() && (ros::WallTime::now() - start).toSec() < 20.0)
  {
    Eigen::Isometry3d T_base_camera;
    if (lookup(*g_tf, "base_link", "fixA_link", T_base_camera))
    {
      error = poseError(T_base_camera * T_camera_cloud, set.T_base_cloud_truth);
      if (error.translation_m < 0.003 && error.rotation_deg < 0.2)
      {
        within = true;
        break;
      }
    }
    ros::WallDuration(0.2).sleep();
  }
  player.stop();
  const double elapsed = (ros::WallTime::now() - start).toSec();
  EXPECT_TRUE(within) << "after " << elapsed << " s the cloud frame is " << error.translation_m * 1e3 << " mm, "
                      << error.rotation_deg << " deg from the truth";
  RecordProperty("converged_after_s", std::to_string(elapsed));

  std_srvs::Trigger save;
  ASSERT_TRUE(ros::service::call("/fixture/calibration/save", save));
  EXPECT_TRUE(save.response.success) << save.response.message;
}

TEST(CalibrationNodelet, NoJointStatesIsReportedAndTfStaysPut)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/nojoints/calibration/calibrate"}, 30.0));
  const sensor_msgs::PointCloud2 cloud = toMsg(*vsc::loadCloudPcd(dataDir() + "multi_0.pcd"), "nj_ir");
  Player player(nh, "/nojoints");
  player.start(nullptr, [&](double) { return &cloud; });
  std::string last;
  EXPECT_TRUE(g_diag->waitForMessage("nojoints/calibration", "no joint states", 10.0, last)) << last;
  const Eigen::Isometry3d expected = kNoJointsGuess * testCameraToCloud().inverse();
  int samples = 0;
  for (int i = 0; i < 15; ++i)
  {
    Eigen::Isometry3d T;
    if (lookup(*g_tf, "base_link", "nj_link", T))
    {
      ++samples;
      const PoseError e = poseError(T, expected);
      EXPECT_LT(e.translation_m, 1e-6) << "sample " << i;
      EXPECT_LT(e.rotation_deg, 1e-4) << "sample " << i;
    }
    ros::WallDuration(0.2).sleep();
  }
  // Every sample seen must be the guess (above); a loaded machine may miss a few lookups.
  EXPECT_GE(samples, 5) << "the initial guess is not being published";
  player.stop();
}

TEST(CalibrationNodelet, InitialFrameWithoutCameraTfIsReportedNotGuessed)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/notf/calibration/calibrate"}, 30.0));
  const sensor_msgs::PointCloud2 cloud = toMsg(*vsc::loadCloudPcd(dataDir() + "multi_0.pcd"), "ntf_ir");
  const vsc::JointPositions joints = vsc::loadJointsYaml(dataDir() + "multi_0.yaml");
  Player player(nh, "/notf");
  player.start([&](double) { return jointMsg(joints); }, [&](double) { return &cloud; });
  std::string last;
  EXPECT_TRUE(g_diag->waitForMessage("notf/calibration", "no TF ntf_link -> ntf_ir", 15.0, last)) << last;
  // Neither the camera frame nor the cloud frame gets a pose from the unusable guess.
  for (int i = 0; i < 10; ++i)
  {
    Eigen::Isometry3d T;
    EXPECT_FALSE(lookup(*g_tf, "base_link", "ntf_link", T)) << "sample " << i;
    EXPECT_FALSE(lookup(*g_tf, "base_link", "ntf_ir", T)) << "sample " << i;
    ros::WallDuration(0.2).sleep();
  }
  player.stop();
}

TEST(CalibrationNodelet, CollectTimeoutCountsFromTheFirstFrame)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/late/calibration/calibrate"}, 30.0));
  ros::WallDuration(5.0).sleep();  // longer than the instance's collect_timeout (4 s), and no cloud yet
  const FixtureSet set = loadMulti("late_ir");
  Player player(nh, "/late");
  // One robot pose only: the collection cannot complete, so only the timeout ends it.
  player.start([&](double) { return jointMsg(set.joints[0]); }, [&](double) { return &set.clouds[0]; });
  std::string last;
  ASSERT_TRUE(g_diag->waitForMessage("late/calibration", "collecting frames (1 of 3)", 15.0, last)) << last;
  const ros::WallTime first_seen = ros::WallTime::now();
  ros::WallDuration(2.0).sleep();
  diagnostic_msgs::DiagnosticStatus status;
  ASSERT_TRUE(g_diag->latest("late/calibration", status));
  EXPECT_NE(status.message.find("collecting frames (1 of 3)"), std::string::npos)
      << "calibrated before collect_timeout had passed since the first frame: " << status.message;
  // Then the timeout calibrates with the one frame there is.
  EXPECT_TRUE(g_diag->waitForMessage("late/calibration", "calibrated", 20.0, last)) << last;
  EXPECT_GT((ros::WallTime::now() - first_seen).toSec(), 2.0);
  player.stop();
}

TEST(CalibrationNodelet, CameraInfoIsUsedAndAMismatchIsReported)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/caminfo/calibration/reset"}, 30.0));
  const std::string node = "caminfo/calibration";
  const FixtureSet set = loadMulti("ci_ir");
  ros::Publisher info_pub = nh.advertise<sensor_msgs::CameraInfo>("/caminfo/camera_info", 1, true);
  Player player(nh, "/caminfo");
  player.start([&](double) { return jointMsg(set.joints[0]); }, [&](double) { return &set.clouds[0]; });
  std::string last;

  // No camera_info yet: fitted from the organized 512x424 cloud.
  EXPECT_TRUE(g_diag->waitForValue(node, "intrinsics source", "fitted", 15.0, last)) << last;
  EXPECT_TRUE(g_diag->waitForValue(node, "intrinsics", "512x424", 1.0, last)) << last;

  // The camera's own camera_info (the fixtures' Kinect V2): used, and the calibration lands on the truth.
  info_pub.publish(vsc::cameraInfoFromIntrinsics(vsc::CameraIntrinsics(), "ci_ir", ros::Time::now()));
  EXPECT_TRUE(g_diag->waitForValue(node, "intrinsics source", "camera_info", 10.0, last)) << last;
  EXPECT_TRUE(g_diag->waitForValue(node, "intrinsics", "from camera_info on /caminfo/camera_info", 1.0, last))
      << last;
  const PoseError error = waitForTruth("ci_link", set.T_base_cloud_truth, 15.0);
  EXPECT_LT(error.translation_m, 0.003);
  EXPECT_LT(error.rotation_deg, 0.2);

  // A camera_info of another size (the QHD stream's beside the SD clouds): reported with both sizes, clouds
  // not used, nothing crashes.
  vsc::CameraIntrinsics qhd;
  qhd.width = 960;
  qhd.height = 540;
  qhd.fx = qhd.fy = 529.97;
  qhd.cx = 477.44;
  qhd.cy = 261.87;
  info_pub.publish(vsc::cameraInfoFromIntrinsics(qhd, "ci_ir", ros::Time::now()));
  ASSERT_TRUE(g_diag->waitForMessage(node, "960x540", 10.0, last)) << last;
  EXPECT_NE(last.find("512x424"), std::string::npos) << last;
  diagnostic_msgs::DiagnosticStatus status;
  ASSERT_TRUE(g_diag->latest(node, status));
  EXPECT_EQ(status.level, diagnostic_msgs::DiagnosticStatus::ERROR) << status.message;
  const std::string used = DiagnosticsWatcher::value(status, "clouds used");
  ros::WallDuration(2.0).sleep();
  ASSERT_TRUE(g_diag->latest(node, status));
  EXPECT_EQ(DiagnosticsWatcher::value(status, "clouds used"), used) << "a cloud was used with the wrong intrinsics";
  Eigen::Isometry3d T;
  EXPECT_TRUE(lookup(*g_tf, "base_link", "ci_link", T)) << "the estimate in force is still published";

  // A camera_info of the clouds' size but of another stream (focal lengths 30 % longer): reported with both
  // intrinsics, clouds not used.
  vsc::CameraIntrinsics other;
  other.fx *= 1.3;
  other.fy *= 1.3;
  info_pub.publish(vsc::cameraInfoFromIntrinsics(other, "ci_ir", ros::Time::now()));
  ASSERT_TRUE(g_diag->waitForMessage(node, "own pixels", 10.0, last)) << last;
  EXPECT_NE(last.find("/caminfo/camera_info"), std::string::npos) << last;
  ASSERT_TRUE(g_diag->latest(node, status));
  EXPECT_EQ(status.level, diagnostic_msgs::DiagnosticStatus::ERROR) << status.message;
  ros::WallDuration(2.0).sleep();
  ASSERT_TRUE(g_diag->latest(node, status));
  EXPECT_EQ(DiagnosticsWatcher::value(status, "clouds used"), used)
      << "a cloud was used with another stream's intrinsics";

  // The right camera_info again: the clouds are used again.
  info_pub.publish(vsc::cameraInfoFromIntrinsics(vsc::CameraIntrinsics(), "ci_ir", ros::Time::now()));
  EXPECT_TRUE(g_diag->waitForValue(node, "intrinsics", "512x424", 10.0, last)) << last;
  bool used_again = false;
  for (int i = 0; i < 50 && !used_again; ++i)
  {
    ros::WallDuration(0.2).sleep();
    used_again = g_diag->latest(node, status) && DiagnosticsWatcher::value(status, "clouds used") != used;
  }
  EXPECT_TRUE(used_again) << status.message;

  // The same cloud unorganized (its finite points only, as some drivers publish): placed on the camera_info's
  // pixels, and used as an image.
  pcl::PointCloud<pcl::PointXYZ> loose;
  for (const auto& p : *vsc::loadCloudPcd(dataDir() + "multi_0.pcd"))
    if (std::isfinite(p.z))
      loose.push_back(p);
  const sensor_msgs::PointCloud2 loose_msg = toMsg(loose, "ci_ir");
  ASSERT_EQ(loose_msg.height, 1u);
  player.start([&](double) { return jointMsg(set.joints[0]); }, [&](double) { return &loose_msg; });
  EXPECT_TRUE(g_diag->waitForValue(node, "intrinsics", "unorganized cloud's points placed on its pixels", 10.0, last))
      << last;
  // Calibrated anew from it (the first cloud after the reset, then tracked), with the uncertainty that only an
  // image gives.
  ASSERT_TRUE(g_diag->latest(node, status));
  const int used_before = std::stoi(DiagnosticsWatcher::value(status, "clouds used"));
  std_srvs::Trigger reset;
  ASSERT_TRUE(ros::service::call("/caminfo/calibration/reset", reset));
  int used_now = used_before;
  for (int i = 0; i < 100 && used_now < used_before + 2; ++i)
  {
    ros::WallDuration(0.2).sleep();
    if (g_diag->latest(node, status))
      used_now = std::stoi(DiagnosticsWatcher::value(status, "clouds used"));
  }
  ASSERT_GE(used_now, used_before + 2);
  EXPECT_NE(DiagnosticsWatcher::value(status, "last predicted 1-sigma").find("mm at the camera centre"),
            std::string::npos)
      << DiagnosticsWatcher::value(status, "last predicted 1-sigma");
  EXPECT_NE(status.level, diagnostic_msgs::DiagnosticStatus::ERROR) << status.message;
  player.stop();
}

TEST(CalibrationNodelet, SurvivesBadInput)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/robust/calibration/reset"}, 30.0));
  const std::string node = "robust/calibration";
  const FixtureSet set = loadMulti("rob_ir");
  Player player(nh, "/robust");
  std::string last;

  // Joint states that name none of the robot's joints, after one whose lengths differ.
  {
    ros::Publisher pub = nh.advertise<sensor_msgs::JointState>("/robust/joint_states", 5);
    ros::WallDuration(0.5).sleep();
    sensor_msgs::JointState bad;
    bad.header.stamp = ros::Time::now();
    bad.name = {"joint_s", "joint_l"};
    bad.position = {0.1};
    pub.publish(bad);
  }
  player.start(
      [](double) {
        sensor_msgs::JointState js;
        js.name = {"gripper_finger", "conveyor"};
        js.position = {0.01, 2.0};
        return js;
      },
      [&](double) { return &set.clouds[0]; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "lack joint", 10.0, last)) << last;

  // NaN-only, empty and truncated clouds.
  pcl::PointCloud<pcl::PointXYZ> nan_cloud(512, 424);
  for (auto& p : nan_cloud.points)
    p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
  const sensor_msgs::PointCloud2 nan_msg = toMsg(nan_cloud, "rob_ir");
  sensor_msgs::PointCloud2 empty_msg = toMsg(pcl::PointCloud<pcl::PointXYZ>(), "rob_ir");
  sensor_msgs::PointCloud2 truncated = set.clouds[0];
  truncated.data.resize(truncated.data.size() / 2);
  // One kind at a time, so that each one's report is the latest when the diagnostics are sampled.
  player.start([&](double) { return jointMsg(set.joints[0]); }, [&](double) { return &nan_msg; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "valid points", 10.0, last)) << last;
  player.start([&](double) { return jointMsg(set.joints[0]); }, [&](double) { return &empty_msg; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "valid points", 10.0, last)) << last;
  player.start([&](double) { return jointMsg(set.joints[0]); }, [&](double) { return &truncated; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "does not match", 10.0, last)) << last;

  // A cloud in a frame that is not the instance's cloud frame.
  sensor_msgs::PointCloud2 elsewhere = set.clouds[0];
  elsewhere.header.frame_id = "no_such_frame";
  player.start([&](double) { return jointMsg(set.joints[0]); }, [&](double) { return &elsewhere; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "expected 'rob_ir'", 10.0, last)) << last;

  // A robot that keeps moving: good clouds, but never a still frame.
  player.start(
      [&](double t) {
        vsc::JointPositions q = set.joints[0];
        q["joint_s"] += 0.3 * std::sin(2.0 * t);
        return jointMsg(q);
      },
      [&](double) { return &set.clouds[0]; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "robot moving", 10.0, last)) << last;
  player.stop();

  diagnostic_msgs::DiagnosticStatus status;
  ASSERT_TRUE(g_diag->latest(node, status));
  EXPECT_EQ(DiagnosticsWatcher::value(status, "clouds used"), "0") << "a bad frame was used";
  EXPECT_EQ(DiagnosticsWatcher::value(status, "estimate is calibrated"), "no (initial guess)");
  Eigen::Isometry3d T;
  ASSERT_TRUE(lookup(*g_tf, "base_link", "rob_link", T));
  const PoseError e = poseError(T, kRobustGuess * testCameraToCloud().inverse());
  EXPECT_LT(e.translation_m, 1e-6);
  EXPECT_LT(e.rotation_deg, 1e-4);

  // Still alive, and so is the manager it shares with /fixture.
  std_srvs::Trigger reset;
  EXPECT_TRUE(ros::service::call("/robust/calibration/reset", reset));
  EXPECT_TRUE(reset.response.success);
  std_srvs::Trigger save;
  EXPECT_TRUE(ros::service::call("/fixture/calibration/save", save));
}

TEST(CalibrationNodelet, CorruptCloudsAreReportedOneByOneAndTheManagerLives)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/badcloud/calibration/reset"}, 30.0));
  const std::string node = "badcloud/calibration";
  const FixtureSet set = loadMulti("bad_ir");
  Player player(nh, "/badcloud");
  std::string last;
  auto still = [&](double) { return jointMsg(set.joints[0]); };

  // Every point infinite.
  pcl::PointCloud<pcl::PointXYZ> inf_cloud(512, 424);
  for (auto& p : inf_cloud.points)
    p.x = p.y = p.z = std::numeric_limits<float>::infinity();
  const sensor_msgs::PointCloud2 inf_msg = toMsg(inf_cloud, "bad_ir");
  player.start(still, [&](double) { return &inf_msg; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "only 0 valid points", 10.0, last)) << last;

  // Zero size: no points, with the fields.
  const sensor_msgs::PointCloud2 zero_msg = toMsg(pcl::PointCloud<pcl::PointXYZ>(0, 0), "bad_ir");
  ASSERT_EQ(zero_msg.width * zero_msg.height, 0u);
  player.start(still, [&](double) { return &zero_msg; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "valid points (the others", 10.0, last)) << last;

  // A point step shorter than the fields, and one longer than the data.
  sensor_msgs::PointCloud2 short_step = set.clouds[0];
  short_step.point_step = 8;
  player.start(still, [&](double) { return &short_step; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "outside point_step", 10.0, last)) << last;
  sensor_msgs::PointCloud2 long_step = set.clouds[0];
  long_step.point_step *= 2;
  long_step.row_step *= 2;
  player.start(still, [&](double) { return &long_step; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "does not match", 10.0, last)) << last;

  // The fixture's cloud in millimetres: refused before it can join the session's frames.
  pcl::PointCloud<pcl::PointXYZ> mm = *vsc::loadCloudPcd(dataDir() + "multi_0.pcd");
  for (auto& p : mm.points)
    p.getVector3fMap() *= 1000.0f;
  const sensor_msgs::PointCloud2 mm_msg = toMsg(mm, "bad_ir");
  player.start(still, [&](double) { return &mm_msg; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "cloud ignored: the cloud's points are", 10.0, last)) << last;
  EXPECT_NE(last.find("millimetres"), std::string::npos) << last;

  // A good frame of a still robot with some coordinates infinite or far beyond any camera's range (these
  // aborted the whole manager in PCL's kd-tree, from the start hypotheses): used without them, and said so.
  pcl::PointCloud<pcl::PointXYZ> corrupt = *vsc::loadCloudPcd(dataDir() + "multi_0.pcd");
  const float values[] = {std::numeric_limits<float>::infinity(), 1e5f, -2e4f, 1e10f, 1e30f};
  for (std::size_t i = 0; i < 500; ++i)
    corrupt[(i * 7919) % corrupt.size()].x = values[i % 5];
  const sensor_msgs::PointCloud2 corrupt_msg = toMsg(corrupt, "bad_ir");
  player.start(still, [&](double) { return &corrupt_msg; });
  EXPECT_TRUE(g_diag->waitForMessage(node, "points with infinite coordinates or beyond 10000 m", 20.0, last)) << last;
  // Long enough for the calibration from the far guess, with its hypotheses, to have run on them.
  diagnostic_msgs::DiagnosticStatus status;
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(30.0);
  while (ros::WallTime::now() < deadline &&
         !(g_diag->latest(node, status) && DiagnosticsWatcher::value(status, "clouds used") != "0" &&
           DiagnosticsWatcher::value(status, "last result") != ""))
    ros::WallDuration(0.2).sleep();
  player.stop();
  ASSERT_TRUE(g_diag->latest(node, status));
  EXPECT_NE(DiagnosticsWatcher::value(status, "clouds used"), "0") << "the corrupt cloud was not used";

  // Still alive, and so is the manager it shares with /fixture.
  std_srvs::Trigger reset;
  EXPECT_TRUE(ros::service::call("/badcloud/calibration/reset", reset));
  EXPECT_TRUE(reset.response.success);
  std_srvs::Trigger save;
  EXPECT_TRUE(ros::service::call("/fixture/calibration/save", save));
}

TEST(CalibrationNodelet, AJointTheJointStatesLackTakesItsMissingJointPosition)
{
  ros::NodeHandle nh;
  ASSERT_TRUE(waitForServices({"/missing/calibration/reset"}, 30.0));
  const FixtureSet set = loadMulti("mj_ir");
  ASSERT_DOUBLE_EQ(set.joints[0].at("joint_t"), 0.2) << "the instance's ~missing_joint_positions";
  vsc::JointPositions arm = set.joints[0];
  arm.erase("joint_t");
  Player player(nh, "/missing");
  player.start([&](double) { return jointMsg(arm); }, [&](double) { return &set.clouds[0]; });
  const PoseError error = waitForTruth("mj_link", set.T_base_cloud_truth, 20.0);
  EXPECT_LT(error.translation_m, 0.003);
  EXPECT_LT(error.rotation_deg, 0.2);
  // The diagnostics (published once a second) count the clouds used.
  diagnostic_msgs::DiagnosticStatus status;
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(5.0);
  while (ros::WallTime::now() < deadline &&
         !(g_diag->latest("missing/calibration", status) && DiagnosticsWatcher::value(status, "clouds used") != "0"))
    ros::WallDuration(0.2).sleep();
  player.stop();
  EXPECT_NE(DiagnosticsWatcher::value(status, "clouds used"), "0");
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_nodelet_ros");
  ros::NodeHandle nh;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer);
  DiagnosticsWatcher diag(nh);
  g_tf = &buffer;
  g_diag = &diag;

  // The instances' camera frames, and the /fixture guess as a TF frame (~initial_frame).
  const Eigen::Isometry3d T_camera_cloud = testCameraToCloud();
  const Eigen::Isometry3d truth = readTruth(dataDir() + "multi_truth.yaml");
  tf2_ros::StaticTransformBroadcaster static_tf;
  std::vector<geometry_msgs::TransformStamped> frames;
  auto add = [&](const Eigen::Isometry3d& T, const std::string& parent, const std::string& child) {
    geometry_msgs::TransformStamped t = tf2::eigenToTransform(T);
    t.header.stamp = ros::Time::now();
    t.header.frame_id = parent;
    t.child_frame_id = child;
    frames.push_back(t);
  };
  add(T_camera_cloud, "fixA_link", "fixA_ir");
  add(T_camera_cloud, "nj_link", "nj_ir");
  add(T_camera_cloud, "rob_link", "rob_ir");
  add(T_camera_cloud, "late_link", "late_ir");
  add(T_camera_cloud, "ci_link", "ci_ir");
  add(T_camera_cloud, "bad_link", "bad_ir");
  add(T_camera_cloud, "mj_link", "mj_ir");
  add(fixtureGuess(truth) * T_camera_cloud.inverse(), "base_link", "fixA_guess");
  static_tf.sendTransform(frames);

  const int result = RUN_ALL_TESTS();
  spinner.stop();
  return result;
}
