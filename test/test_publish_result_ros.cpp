// Rostest of publish_result (test/publish_result.test):
//   - launch/publish_result.launch on the stored record test/data/result_kinect2_link.yaml puts the file's
//     transform on TF (the expected values are read from the file here, with yaml-cpp, not with the reader
//     that the node uses);
//   - the launch snippet written beside a fresh result (writeResultFiles) publishes that result;
//   - a missing or malformed file makes the node exit with status 2 and a message naming the file.
#include "ros_test_helpers.h"
#include "test_util.h"

#include "virtual_sensor_calibration/core/result_io.h"

#include <gtest/gtest.h>
#include <ros/ros.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>
#include <yaml-cpp/yaml.h>

#include <csignal>
#include <cstdio>
#include <string>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

using namespace vsc_test;

namespace
{
tf2_ros::Buffer* g_tf = nullptr;

struct FileTransform
{
  std::string parent, child;
  Eigen::Isometry3d T_parent_child = Eigen::Isometry3d::Identity();
};

// The transform a result file holds, read directly from its keys.
FileTransform readFileTransform(const std::string& path)
{
  const YAML::Node n = YAML::LoadFile(path);
  FileTransform f;
  f.parent = n["parent_frame"].as<std::string>();
  f.child = n["child_frame"].as<std::string>();
  const auto t = n["translation"].as<std::vector<double>>();
  const auto q = n["rotation_xyzw"].as<std::vector<double>>();
  f.T_parent_child.translation() = Eigen::Vector3d(t.at(0), t.at(1), t.at(2));
  f.T_parent_child.linear() = Eigen::Quaterniond(q.at(3), q.at(0), q.at(1), q.at(2)).normalized().toRotationMatrix();
  return f;
}

bool waitForTransform(const std::string& parent, const std::string& child, double timeout_s, Eigen::Isometry3d& T)
{
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (ros::ok() && ros::WallTime::now() < end)
  {
    if (lookup(*g_tf, parent, child, T))
      return true;
    ros::WallDuration(0.1).sleep();
  }
  return false;
}

void expectSamePose(const Eigen::Isometry3d& published, const Eigen::Isometry3d& expected)
{
  const PoseError e = poseError(published, expected);
  EXPECT_LT(e.translation_m, 1e-6) << "published " << published.translation().transpose() << ", file "
                                   << expected.translation().transpose();
  EXPECT_LT(e.rotation_deg, 1e-4);
}

struct RunResult
{
  int code = -1;
  std::string output;
};

// Runs a command through the shell with stderr folded into stdout.
RunResult run(const std::string& command)
{
  RunResult r;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe)
    return r;
  char buf[512];
  while (fgets(buf, sizeof(buf), pipe))
    r.output += buf;
  const int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

const std::string kNode = std::string(VSC_TOOL_DIR) + "/publish_result";
}  // namespace

TEST(PublishResult, LaunchFilePublishesTheFileTransform)
{
  std::string result_file;
  ASSERT_TRUE(ros::NodeHandle("~").getParam("result_file", result_file));
  const FileTransform f = readFileTransform(result_file);
  ASSERT_FALSE(f.T_parent_child.isApprox(Eigen::Isometry3d::Identity()));
  Eigen::Isometry3d T;
  ASSERT_TRUE(waitForTransform(f.parent, f.child, 20.0, T)) << f.parent << " -> " << f.child << " never arrived";
  expectSamePose(T, f.T_parent_child);
}

TEST(PublishResult, SnippetBesideAFreshResultPublishesIt)
{
  TempDir dir;
  vsc::CalibrationResult result;
  result.T_base_camera = vsc::poseFromXyzRpy({0.91, -0.87, 0.52}, {-1.68, 0.04, 0.71});
  result.converged = true;
  result.rmse_m = 0.002;
  const std::string yaml = dir.file("snippet_cam.yaml");
  vsc::writeResultFiles(vsc::makeRecord(result, "base_link", "snippet_cam_link"), yaml);
  const FileTransform f = readFileTransform(yaml);

  // roslaunch of the snippet, against the test's master (ROS_MASTER_URI is inherited).
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  setpgid(pid, pid);
  if (pid == 0)
  {
    setpgid(0, 0);
    execlp("roslaunch", "roslaunch", dir.file("snippet_cam.launch").c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  Eigen::Isometry3d T;
  const bool arrived = waitForTransform(f.parent, f.child, 40.0, T);
  kill(-pid, SIGINT);
  int status = 0;
  waitpid(pid, &status, 0);
  ASSERT_TRUE(arrived) << "the launch snippet did not publish " << f.parent << " -> " << f.child;
  expectSamePose(T, f.T_parent_child);
}

TEST(PublishResult, BadFileExitsWithItsName)
{
  TempDir dir;
  const std::string missing = dir.file("no_such_result.yaml");
  const RunResult a = run(kNode + " " + missing);
  EXPECT_EQ(a.code, 2) << a.output;
  EXPECT_NE(a.output.find(missing), std::string::npos) << a.output;

  const std::string partial = dir.file("partial_result.yaml");
  writeFile(partial, "parent_frame: base_link\nchild_frame: bad_link\ntranslation: [1, 2, 3]\n");
  const RunResult b = run(kNode + " _result_file:=" + partial + " __name:=publish_result_bad");
  EXPECT_EQ(b.code, 2) << b.output;
  EXPECT_NE(b.output.find(partial), std::string::npos) << b.output;
  EXPECT_NE(b.output.find("rotation_xyzw"), std::string::npos) << b.output;

  const RunResult c = run(kNode + " __name:=publish_result_none");
  EXPECT_EQ(c.code, 2) << c.output;
  EXPECT_NE(c.output.find("result_file"), std::string::npos) << c.output;
  // Nothing was published for the bad file.
  Eigen::Isometry3d T;
  EXPECT_FALSE(lookup(*g_tf, "base_link", "bad_link", T));
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_publish_result_ros");
  ros::NodeHandle nh;
  ros::AsyncSpinner spinner(1);
  spinner.start();
  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer);
  g_tf = &buffer;
  const int status = RUN_ALL_TESTS();
  spinner.stop();
  return status;
}
