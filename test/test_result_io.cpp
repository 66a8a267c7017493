// Result files: YAML, roslaunch and URDF snippets, atomic writes with a .bak of the previous file.
#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/frame_io.h"
#include "virtual_sensor_calibration/core/result_io.h"
#include "virtual_sensor_calibration/core/settings.h"
#include "test_util.h"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <regex>

#include <cstdlib>
#include <fstream>
#include <functional>
#include <sstream>
#include <utility>
#include <vector>
#include <sys/stat.h>

namespace vsc = virtual_sensor_calibration;

namespace
{
std::string slurp(const std::string& path)
{
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
bool exists(const std::string& path)
{
  struct stat st;
  return stat(path.c_str(), &st) == 0;
}

vsc::CalibrationResult sampleResult()
{
  vsc::CalibrationResult r;
  r.T_base_camera = vsc::poseFromXyzRpy({1.02, 0.30, 0.36}, {-1.745, 0.01, 1.5708});
  r.converged = true;
  r.rmse_m = 0.0012;
  r.inlier_ratio = 0.71;
  r.frame_count = 3;
  return r;
}
}  // namespace

TEST(ResultIo, YamlRoundTrip)
{
  const vsc_test::TempDir temp;  // removed with what the test wrote
  const std::string& dir = temp.path();
  const vsc::ResultRecord record = vsc::makeRecord(sampleResult(), "base_link", "kinect2_ir_optical_frame");
  vsc::writeResultFiles(record, dir + "/camera.yaml");
  const vsc::ResultRecord back = vsc::readResultYaml(dir + "/camera.yaml");
  EXPECT_EQ(back.parent_frame, "base_link");
  EXPECT_EQ(back.child_frame, "kinect2_ir_optical_frame");
  EXPECT_TRUE(back.T_parent_child.isApprox(record.T_parent_child, 1e-8));
  EXPECT_TRUE(back.converged);
  EXPECT_DOUBLE_EQ(back.rmse_m, 0.0012);
  EXPECT_DOUBLE_EQ(back.inlier_ratio, 0.71);
  EXPECT_EQ(back.frame_count, 3);
  EXPECT_EQ(back.stamp, record.stamp);
  EXPECT_EQ(back.stamp.size(), 20u);  // 2026-12-13T19:30:00Z
  // rpy in the file matches the quaternion.
  const YAML::Node n = YAML::LoadFile(dir + "/camera.yaml");
  const auto rpy = n["rpy"].as<std::vector<double>>();
  EXPECT_TRUE(vsc::poseFromXyzRpy({0, 0, 0}, {rpy[0], rpy[1], rpy[2]}).linear().isApprox(record.T_parent_child.linear(), 1e-7));
}

TEST(ResultIo, ChildFrameThroughCameraTransforms)
{
  // The published transform moves the estimate of the optical frame to the camera's root frame.
  const vsc::CalibrationResult r = sampleResult();
  const Eigen::Isometry3d T_optical_link = vsc::poseFromXyzRpy({0, 0, 0}, {-M_PI / 2, 0, -M_PI / 2}).inverse();
  const vsc::ResultRecord record = vsc::makeRecord(r, "base_link", "kinect2_link", T_optical_link);
  EXPECT_TRUE((record.T_parent_child * T_optical_link.inverse()).isApprox(r.T_base_camera, 1e-9));
}

TEST(ResultIo, SnippetsCarryThePose)
{
  const vsc_test::TempDir temp;  // removed with what the test wrote
  const std::string& dir = temp.path();
  const vsc::ResultRecord record = vsc::makeRecord(sampleResult(), "base_link", "kinect2_link");
  vsc::writeResultFiles(record, dir + "/cal.yaml");
  // The launch snippet runs publish_result on the YAML beside it, and shows the pose in its comment.
  const std::string launch = slurp(dir + "/cal.launch");
  EXPECT_NE(launch.find("type=\"publish_result\""), std::string::npos) << launch;
  EXPECT_NE(launch.find("<param name=\"result_file\" value=\"$(dirname)/cal.yaml\"/>"), std::string::npos) << launch;
  EXPECT_EQ(launch.find("static_transform_publisher"), std::string::npos) << launch;
  EXPECT_NE(launch.find("base_link -> kinect2_link"), std::string::npos) << launch;
  const auto xyz_at = launch.find("xyz ");
  const auto quat_at = launch.find("quaternion xyzw ");
  ASSERT_NE(xyz_at, std::string::npos) << launch;
  ASSERT_NE(quat_at, std::string::npos) << launch;
  std::istringstream xyz(launch.substr(xyz_at + 4));
  std::istringstream quat(launch.substr(quat_at + 16));
  double v[7];
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE(xyz >> v[i]);
  for (int i = 3; i < 7; ++i)
    ASSERT_TRUE(quat >> v[i]);
  const Eigen::Isometry3d T = vsc::poseFromXyzQuat({v[0], v[1], v[2]}, Eigen::Quaterniond(v[6], v[3], v[4], v[5]));
  EXPECT_TRUE(T.isApprox(record.T_parent_child, 1e-7));

  const std::string urdf = slurp(dir + "/cal.urdf");
  EXPECT_NE(urdf.find("<joint name=\"kinect2_link_mount_joint\" type=\"fixed\">"), std::string::npos);
  EXPECT_NE(urdf.find("<parent link=\"base_link\"/>"), std::string::npos);
  const auto rpy_at = urdf.find("rpy=\"") + 5;
  std::istringstream rpy(urdf.substr(rpy_at));
  double r, p, y;
  ASSERT_TRUE(rpy >> r >> p >> y);
  EXPECT_TRUE(vsc::poseFromXyzRpy({0, 0, 0}, {r, p, y}).linear().isApprox(record.T_parent_child.linear(), 1e-7));
}

TEST(ResultIo, PreviousFileIsKeptAsBak)
{
  const vsc_test::TempDir temp;  // removed with what the test wrote
  const std::string& dir = temp.path();
  vsc::ResultRecord first = vsc::makeRecord(sampleResult(), "base_link", "kinect2_link");
  vsc::writeResultFiles(first, dir + "/cal.yaml");
  EXPECT_FALSE(exists(dir + "/cal.yaml.bak"));
  vsc::ResultRecord second = first;
  second.T_parent_child.translation().x() += 0.01;
  vsc::writeResultFiles(second, dir + "/cal.yaml");
  EXPECT_TRUE(exists(dir + "/cal.yaml.bak"));
  EXPECT_TRUE(exists(dir + "/cal.launch.bak"));
  EXPECT_TRUE(vsc::readResultYaml(dir + "/cal.yaml.bak").T_parent_child.isApprox(first.T_parent_child, 1e-9));
  EXPECT_TRUE(vsc::readResultYaml(dir + "/cal.yaml").T_parent_child.isApprox(second.T_parent_child, 1e-9));
  // No temporary file is left behind.
  EXPECT_EQ(std::system(("ls " + dir + " | grep -q tmp").c_str()) == 0, false);
}

// The joint offsets get files of their own, and the corrected URDF origins pose each link at the reported joint
// positions where the offsets put it: the snippet pasted into the URDF gives the same forward kinematics as the
// offsets added to the joints.
TEST(ResultIo, JointOffsetFilesAndCorrectedOriginsPoseTheLinksAsTheOffsetsDo)
{
  const std::string urdf_path = VSC_SOURCE_DIR "/urdf/sia5.urdf";
  const auto model = vsc::RobotModel::fromUrdfFile(urdf_path);
  vsc::CalibrationResult result = sampleResult();
  const std::vector<std::pair<std::string, double>> offsets = {{"joint_u", 0.0042}, {"joint_e", -0.0031}, {"joint_r", 0.0025}};
  for (const auto& o : offsets)
    result.corrections.joints.push_back({o.first, true, true, o.second, 0.0004, ""});
  const std::string hint = "a view at joint_r +28.6 deg from the pose of frame 2 would make it observable (to 0.030 deg)";
  result.corrections.joints.push_back({"joint_t", false, false, 0.0, 0.02, hint});  // not observed: held at 0
  const vsc::ResultRecord record = vsc::makeRecord(result, "base_link", "kinect2_link");
  ASSERT_TRUE(vsc::hasJointOffsets(record));

  const vsc_test::TempDir temp;  // removed with what the test wrote
  const std::string& dir = temp.path();
  vsc::writeResultFiles(record, dir + "/plain.yaml");  // without the model: only the pose files
  EXPECT_FALSE(exists(dir + "/plain.joint_offsets.yaml"));
  vsc::writeResultFiles(record, dir + "/cal.yaml", model.get());
  const YAML::Node y = YAML::LoadFile(dir + "/cal.joint_offsets.yaml");
  for (const auto& o : offsets)
  {
    EXPECT_NEAR(y["joint_offsets"][o.first]["value"].as<double>(), o.second, 1e-9) << o.first;
    EXPECT_NEAR(y["joint_offsets"][o.first]["sigma"].as<double>(), 0.0004, 1e-9) << o.first;
    EXPECT_TRUE(y["joint_offsets"][o.first]["estimated"].as<bool>()) << o.first;
  }
  EXPECT_FALSE(y["joint_offsets"]["joint_t"]["estimated"].as<bool>());
  EXPECT_FALSE(y["joint_offsets"]["joint_t"]["observable"].as<bool>());
  EXPECT_EQ(y["joint_offsets"]["joint_t"]["hint"].as<std::string>(), hint);
  EXPECT_FALSE(y["joint_offsets"]["joint_u"]["hint"]) << "an estimated joint needs no hint";

  // Paste the snippet's origins into the URDF.
  const std::string snippet = slurp(dir + "/cal.joints.urdf");
  EXPECT_EQ(snippet.find("joint_t"), std::string::npos) << "a joint held at 0 is not corrected";
  std::string urdf = slurp(urdf_path);
  const std::regex joint_re("<joint name=\"([a-z_]+)\">[^\n]*\n\\s*(<origin[^>]*/>)");
  int pasted = 0;
  for (std::sregex_iterator it(snippet.begin(), snippet.end(), joint_re), end; it != end; ++it, ++pasted)
  {
    const std::string name = (*it)[1], origin = (*it)[2];
    const std::size_t at = urdf.find("<joint name=\"" + name + "\"");
    ASSERT_NE(at, std::string::npos) << name;
    const std::size_t o0 = urdf.find("<origin", at), o1 = urdf.find("/>", o0) + 2;
    urdf.replace(o0, o1 - o0, origin);
  }
  EXPECT_EQ(pasted, 3);
  const auto corrected = vsc::RobotModel::fromUrdfString(urdf, {}, VSC_SOURCE_DIR "/urdf");

  const vsc::JointPositions reported = {{"joint_s", 0.4}, {"joint_l", 0.3}, {"joint_e", -0.2}, {"joint_u", 0.5},
                                        {"joint_r", 0.3}, {"joint_b", -0.6}, {"joint_t", 0.2}};
  vsc::JointPositions shifted = reported;
  for (const auto& o : offsets)
    shifted[o.first] += o.second;
  const vsc::PosedRobot a = corrected->forwardKinematics(reported), b = model->forwardKinematics(shifted),
                        nominal = model->forwardKinematics(reported);
  ASSERT_EQ(a.T_base_link.size(), b.T_base_link.size());
  double moved = 0.0;
  for (std::size_t k = 0; k < a.T_base_link.size(); ++k)
  {
    EXPECT_LT((a.T_base_link[k].translation() - b.T_base_link[k].translation()).norm(), 1e-7) << model->linkNames()[k];
    EXPECT_LT((a.T_base_link[k].linear() - b.T_base_link[k].linear()).norm(), 1e-7) << model->linkNames()[k];
    moved = std::max(moved, (nominal.T_base_link[k].translation() - b.T_base_link[k].translation()).norm());
  }
  EXPECT_GT(moved, 1e-3) << "the offsets must move the links for the comparison to mean anything";
  EXPECT_THROW(model->jointOrigin("no_such_joint"), vsc::InputError);
}

TEST(ResultIo, BadFilesNameThemselves)
{
  const vsc_test::TempDir temp;  // removed with what the test wrote
  const std::string& dir = temp.path();
  EXPECT_THROW(vsc::readResultYaml(dir + "/missing.yaml"), vsc::InputError);
  std::ofstream(dir + "/partial.yaml") << "parent_frame: base_link\nchild_frame: cam\n";
  try
  {
    vsc::readResultYaml(dir + "/partial.yaml");
    FAIL();
  }
  catch (const vsc::InputError& e)
  {
    EXPECT_NE(std::string(e.what()).find("translation"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("partial.yaml"), std::string::npos) << e.what();
  }
  EXPECT_THROW(vsc::writeResultFiles(vsc::makeRecord(sampleResult(), "a", "b"), "/nonexistent_dir/x.yaml"),
               vsc::InputError);

  // Files that parse but hold no valid transform: the message names the file and the problem.
  const std::string pose = "translation: [1, 2, 3]\n";
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"parent_frame: base_link\nchild_frame: base_link\n" + pose + "rotation_xyzw: [0, 0, 0, 1]\n", "different"},
      {"parent_frame: ''\nchild_frame: cam\n" + pose + "rotation_xyzw: [0, 0, 0, 1]\n", "non-empty"},
      {"parent_frame: base_link\nchild_frame: cam\n" + pose + "rotation_xyzw: [0, 0, 0, 0]\n", "unit quaternion"},
      {"parent_frame: base_link\nchild_frame: cam\n" + pose + "rotation_xyzw: [0, 0, 0.5, 0.5]\n", "unit quaternion"},
      {"parent_frame: base_link\nchild_frame: cam\ntranslation: [1, .nan, 3]\nrotation_xyzw: [0, 0, 0, 1]\n",
       "not finite"},
      {"parent_frame: base_link\nchild_frame: cam\ntranslation: [1, x, 3]\nrotation_xyzw: [0, 0, 0, 1]\n", "bad.yaml"},
  };
  for (const auto& [content, expected] : bad)
  {
    std::ofstream(dir + "/bad.yaml", std::ios::trunc) << content;
    try
    {
      vsc::readResultYaml(dir + "/bad.yaml");
      ADD_FAILURE() << "accepted:\n" << content;
    }
    catch (const vsc::InputError& e)
    {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.yaml"), std::string::npos) << e.what();
    }
  }
  // A quaternion rounded in a hand-edited file is accepted and normalised.
  std::ofstream(dir + "/rounded.yaml") << "parent_frame: base_link\nchild_frame: cam\n" << pose
                                       << "rotation_xyzw: [0, 0, 0.7071, 0.7071]\n";
  const vsc::ResultRecord rounded = vsc::readResultYaml(dir + "/rounded.yaml");
  EXPECT_TRUE(rounded.T_parent_child.linear().isApprox(Eigen::Matrix3d(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())), 1e-6));
}

// Every YAML file the package reads says the same of a text that yaml-cpp cannot parse: which file, and where.
TEST(ResultIo, EveryYamlReaderWordsAParseErrorAlike)
{
  const vsc_test::TempDir temp;  // removed with what the test wrote
  const std::string& dir = temp.path();
  const std::vector<std::pair<std::string, std::function<void(const std::string&)>>> readers = {
      {"result.yaml", [](const std::string& p) { vsc::readResultYaml(p); }},
      {"params.yaml",
       [](const std::string& p) {
         vsc::CalibrationSettings settings;
         vsc::loadParametersYaml(p, settings);
       }},
      {"joints.yaml", [](const std::string& p) { vsc::loadJointsYaml(p); }},
      {"camera_info.yaml", [](const std::string& p) { vsc::loadCameraInfoYaml(p); }},
  };
  for (const auto& [name, read] : readers)
  {
    const std::string path = dir + "/" + name;
    std::ofstream(path, std::ios::trunc) << "name: [a, b\nposition: {\n";
    try
    {
      read(path);
      ADD_FAILURE() << name << ": a broken text was accepted";
    }
    catch (const vsc::InputError& e)
    {
      const std::string what = e.what();
      EXPECT_NE(what.find("'" + path + "': not valid YAML ("), std::string::npos) << what;
      EXPECT_NE(what.find("line "), std::string::npos) << what;
    }
  }
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// Every estimate goes into the YAML with its sigma and whether the frames observed it, and into the log lines.
TEST(ResultIo, CorrectionsAreInTheYamlAndTheLogWithTheirSigmas)
{
  vsc::CalibrationResult result = sampleResult();
  vsc::ModelCorrections& c = result.corrections;
  c.depth_offset_estimated = c.depth_offset_observed = true;
  c.depth_offset_m = -0.0021;
  c.depth_offset_sigma_m = 0.0004;
  c.depth_scale_estimated = true;  // asked for, not observed: held at 1
  c.depth_scale_sigma = 0.003;
  c.time_offset_estimated = c.time_offset_observed = true;
  c.time_offset_s = 0.0123;
  c.time_offset_sigma_s = 0.0011;
  const vsc_test::TempDir temp;  // removed with what the test wrote
  const std::string& dir = temp.path();
  vsc::writeResultFiles(vsc::makeRecord(result, "base_link", "kinect2_link"), dir + "/c.yaml");
  const YAML::Node corrections = YAML::LoadFile(dir + "/c.yaml")["corrections"];
  ASSERT_TRUE(corrections.IsMap());
  EXPECT_DOUBLE_EQ(corrections["depth_offset_m"]["value"].as<double>(), -0.0021);
  EXPECT_DOUBLE_EQ(corrections["depth_offset_m"]["sigma"].as<double>(), 0.0004);
  EXPECT_TRUE(corrections["depth_offset_m"]["estimated"].as<bool>());
  EXPECT_DOUBLE_EQ(corrections["depth_scale"]["value"].as<double>(), 1.0);
  EXPECT_FALSE(corrections["depth_scale"]["estimated"].as<bool>());
  EXPECT_DOUBLE_EQ(corrections["time_offset_s"]["value"].as<double>(), 0.0123);
  EXPECT_DOUBLE_EQ(corrections["time_offset_s"]["sigma"].as<double>(), 0.0011);
  EXPECT_TRUE(corrections["time_offset_s"]["estimated"].as<bool>());
  const std::vector<std::string> lines = vsc::correctionsText(c);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0], "depth offset -2.10 +- 0.40 mm");
  EXPECT_NE(lines[1].find("depth scale held at 1"), std::string::npos) << lines[1];
  EXPECT_NE(lines[2].find("time offset 12.30 +- 1.10 ms"), std::string::npos) << lines[2];
  c.time_offset_observed = false;
  c.time_offset_sigma_s = 0.0;
  EXPECT_NE(vsc::correctionsText(c)[2].find("the robot was still"), std::string::npos);
  // Nothing asked for: no corrections block.
  vsc::writeResultFiles(vsc::makeRecord(sampleResult(), "base_link", "kinect2_link"), dir + "/plain.yaml");
  EXPECT_FALSE(YAML::LoadFile(dir + "/plain.yaml")["corrections"]);
  EXPECT_TRUE(vsc::correctionsText(vsc::ModelCorrections()).empty());
}
