// End-to-end tests of the command-line tools: the built `calibrate` and `simulate` executables are run as
// subprocesses on the fixtures in test/data and on files written here, and their exit codes, stdout (JSON)
// and stderr (human messages) are checked against the contract in the design notes.
#include "fixtures.h"
#include "test_util.h"
#include "run_tool.h"

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/sim/kinect_simulator.h"
#include "virtual_sensor_calibration/core/result_io.h"
#include "virtual_sensor_calibration/core/robot_model.h"
#include "../src/core/yaml_text.h"

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <pcl/io/pcd_io.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#ifndef VSC_SOURCE_DIR
#error "VSC_SOURCE_DIR must be defined (the package source directory)"
#endif
#ifndef VSC_TOOL_DIR
#error "VSC_TOOL_DIR must be defined (the directory of the built tools)"
#endif

namespace vsc = virtual_sensor_calibration;
namespace fs = std::filesystem;
using vsc_test::TempDir;
using vsc_test::writeFile;
using vsc_test::RunResult;
using vsc_test::run;

namespace
{
using vsc_test::errorDeg;
using vsc_test::errorMm;
using vsc_test::readTruth;

const std::string kSource = VSC_SOURCE_DIR;
const std::string kData = kSource + "/test/data";
const std::string kUrdf = kSource + "/urdf/sia5.urdf";
const std::string kCalibrate = std::string(VSC_TOOL_DIR) + "/calibrate";
const std::string kSimulate = std::string(VSC_TOOL_DIR) + "/simulate";
const std::string kBench = std::string(VSC_TOOL_DIR) + "/bench";

RunResult calibrate(const std::vector<std::string>& args) { return run(kCalibrate, args); }

bool contains(const std::string& haystack, const std::string& needle)
{
  return haystack.find(needle) != std::string::npos;
}

// ---- a minimal JSON reader (enough to check the tool's output strictly) --------------------------------

struct Json
{
  enum class Type { Null, Bool, Number, String, Array, Object } type = Type::Null;
  bool b = false;
  double number = 0.0;
  std::string text;
  std::vector<Json> items;
  std::vector<std::pair<std::string, Json>> members;

  const Json* get(const std::string& key) const
  {
    for (const auto& m : members)
      if (m.first == key)
        return &m.second;
    return nullptr;
  }
  bool has(const std::string& key) const { return get(key) != nullptr; }
};

class JsonParser
{
public:
  explicit JsonParser(const std::string& s) : s_(s) {}

  // Parses exactly one value followed only by white space; throws std::runtime_error otherwise.
  Json parseDocument()
  {
    Json v = value();
    skip();
    if (pos_ != s_.size())
      fail("trailing text after the JSON value");
    return v;
  }

private:
  [[noreturn]] void fail(const std::string& what) const
  {
    throw std::runtime_error(what + " at offset " + std::to_string(pos_));
  }
  void skip()
  {
    while (pos_ < s_.size() && (s_[pos_] == ' ' || s_[pos_] == '\n' || s_[pos_] == '\r' || s_[pos_] == '\t'))
      ++pos_;
  }
  bool literal(const char* word)
  {
    const std::string w(word);
    if (s_.compare(pos_, w.size(), w) != 0)
      return false;
    pos_ += w.size();
    return true;
  }
  Json value()
  {
    skip();
    if (pos_ >= s_.size())
      fail("unexpected end");
    Json v;
    const char c = s_[pos_];
    if (c == '{')
    {
      v.type = Json::Type::Object;
      ++pos_;
      skip();
      if (pos_ < s_.size() && s_[pos_] == '}')
        return ++pos_, v;
      while (true)
      {
        skip();
        if (pos_ >= s_.size() || s_[pos_] != '"')
          fail("expected a key");
        std::string key = string();
        for (const auto& m : v.members)
          if (m.first == key)
            fail("duplicate key '" + key + "'");
        skip();
        if (pos_ >= s_.size() || s_[pos_] != ':')
          fail("expected ':'");
        ++pos_;
        v.members.emplace_back(key, value());
        skip();
        if (pos_ < s_.size() && s_[pos_] == ',')
          ++pos_;
        else if (pos_ < s_.size() && s_[pos_] == '}')
          return ++pos_, v;
        else
          fail("expected ',' or '}'");
      }
    }
    if (c == '[')
    {
      v.type = Json::Type::Array;
      ++pos_;
      skip();
      if (pos_ < s_.size() && s_[pos_] == ']')
        return ++pos_, v;
      while (true)
      {
        v.items.push_back(value());
        skip();
        if (pos_ < s_.size() && s_[pos_] == ',')
          ++pos_;
        else if (pos_ < s_.size() && s_[pos_] == ']')
          return ++pos_, v;
        else
          fail("expected ',' or ']'");
      }
    }
    if (c == '"')
    {
      v.type = Json::Type::String;
      v.text = string();
      return v;
    }
    if (literal("true"))
      return v.type = Json::Type::Bool, v.b = true, v;
    if (literal("false"))
      return v.type = Json::Type::Bool, v.b = false, v;
    if (literal("null"))
      return v;
    // A number, in JSON's own grammar (no leading '+', no "nan" or "inf").
    const std::size_t start = pos_;
    if (s_[pos_] == '-')
      ++pos_;
    if (pos_ >= s_.size() || !std::isdigit(static_cast<unsigned char>(s_[pos_])))
      fail("unexpected character");
    while (pos_ < s_.size() && (std::isdigit(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '.' ||
                                s_[pos_] == 'e' || s_[pos_] == 'E' || s_[pos_] == '-' || s_[pos_] == '+'))
      ++pos_;
    const std::string number = s_.substr(start, pos_ - start);
    char* end = nullptr;
    v.type = Json::Type::Number;
    v.number = std::strtod(number.c_str(), &end);
    if (end != number.c_str() + number.size())
      fail("bad number '" + number + "'");
    return v;
  }
  std::string string()
  {
    ++pos_;  // opening quote
    std::string out;
    while (pos_ < s_.size() && s_[pos_] != '"')
    {
      const char c = s_[pos_++];
      if (static_cast<unsigned char>(c) < 0x20)
        fail("control character in a string");
      if (c != '\\')
      {
        out += c;
        continue;
      }
      if (pos_ >= s_.size())
        fail("unfinished escape");
      const char e = s_[pos_++];
      switch (e)
      {
        case 'n': out += '\n'; break;
        case 't': out += '\t'; break;
        case 'r': out += '\r'; break;
        case 'b': out += '\b'; break;
        case 'f': out += '\f'; break;
        case 'u':
          if (pos_ + 4 > s_.size())
            fail("short \\u escape");
          out += '?';
          pos_ += 4;
          break;
        case '"': case '\\': case '/': out += e; break;
        default: fail(std::string("bad escape \\") + e);
      }
    }
    if (pos_ >= s_.size())
      fail("unterminated string");
    ++pos_;
    return out;
  }

  const std::string& s_;
  std::size_t pos_ = 0;
};

// Checks that `text` is exactly one JSON object, and returns it.
::testing::AssertionResult parseJsonObject(const std::string& text, Json& out)
{
  try
  {
    out = JsonParser(text).parseDocument();
  }
  catch (const std::exception& e)
  {
    return ::testing::AssertionFailure() << "stdout is not one JSON value (" << e.what() << "):\n" << text;
  }
  if (out.type != Json::Type::Object)
    return ::testing::AssertionFailure() << "stdout is JSON but not an object:\n" << text;
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult numberArray(const Json& obj, const std::string& key, std::size_t n, std::vector<double>& out)
{
  const Json* v = obj.get(key);
  if (!v)
    return ::testing::AssertionFailure() << "missing key '" << key << "'";
  if (v->type != Json::Type::Array || v->items.size() != n)
    return ::testing::AssertionFailure() << "'" << key << "' is not an array of " << n;
  out.clear();
  for (const auto& item : v->items)
  {
    if (item.type != Json::Type::Number || !std::isfinite(item.number))
      return ::testing::AssertionFailure() << "'" << key << "' holds a non-number";
    out.push_back(item.number);
  }
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult finiteNumber(const Json& obj, const std::string& key, double& out)
{
  const Json* v = obj.get(key);
  if (!v)
    return ::testing::AssertionFailure() << "missing key '" << key << "'";
  if (v->type != Json::Type::Number || !std::isfinite(v->number))
    return ::testing::AssertionFailure() << "'" << key << "' is not a finite number";
  out = v->number;
  return ::testing::AssertionSuccess();
}

// The contract's keys, with their types; returns the pose they carry.
::testing::AssertionResult checkContract(const Json& j, Eigen::Isometry3d& pose)
{
  const Json* converged = j.get("converged");
  if (!converged || converged->type != Json::Type::Bool)
    return ::testing::AssertionFailure() << "'converged' missing or not a bool";
  double frame_count = 0, total_ms = 0;
  auto r = finiteNumber(j, "frame_count", frame_count);
  if (!r)
    return r;
  if (frame_count != std::floor(frame_count))
    return ::testing::AssertionFailure() << "'frame_count' is not an integer";
  std::vector<double> t, q, rpy;
  if (!(r = numberArray(j, "translation", 3, t)) || !(r = numberArray(j, "rotation_xyzw", 4, q)) ||
      !(r = numberArray(j, "rpy", 3, rpy)))
    return r;
  // rmse and inlier ratio may be null for a run that found nothing; present they must be.
  for (const char* key : {"rmse_m", "inlier_ratio"})
    if (!j.has(key))
      return ::testing::AssertionFailure() << "missing key '" << key << "'";
  const Json* time = j.get("time_ms");
  if (!time || time->type != Json::Type::Object)
    return ::testing::AssertionFailure() << "'time_ms' missing or not an object";
  if (!(r = finiteNumber(*time, "total", total_ms)))
    return ::testing::AssertionFailure() << "time_ms: " << r.message();
  if (total_ms < 0.0)
    return ::testing::AssertionFailure() << "time_ms.total is negative";
  const Eigen::Quaterniond quat(q[3], q[0], q[1], q[2]);
  if (std::abs(quat.norm() - 1.0) > 1e-6)
    return ::testing::AssertionFailure() << "rotation_xyzw is not a unit quaternion (norm " << quat.norm() << ")";
  const Eigen::Matrix3d R_rpy = vsc::poseFromXyzRpy({0, 0, 0}, {rpy[0], rpy[1], rpy[2]}).linear();
  const double disagreement = vsc::rotationAngleRad(R_rpy, quat.toRotationMatrix());
  if (disagreement > 1e-6)
    return ::testing::AssertionFailure() << "rpy and rotation_xyzw disagree by " << disagreement << " rad";
  pose = vsc::poseFromXyzQuat({t[0], t[1], t[2]}, quat);
  return ::testing::AssertionSuccess();
}

// ---- fixtures and inputs ---------------------------------------------------------------------------------

std::string readText(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string xyzRpyText(const Eigen::Isometry3d& T)
{
  const Eigen::Vector3d t = T.translation();
  const Eigen::Vector3d rpy = vsc::rpyFromRotation(T.linear());
  std::ostringstream out;
  out.precision(12);
  out << t.x() << " " << t.y() << " " << t.z() << " " << rpy.x() << " " << rpy.y() << " " << rpy.z();
  return out.str();
}

// The truth moved by `offset_m` and turned by `angle_deg` about `axis` through the camera's own centre.
Eigen::Isometry3d perturbed(const Eigen::Isometry3d& truth, const Eigen::Vector3d& offset_m, double angle_deg,
                            const Eigen::Vector3d& axis)
{
  Eigen::Isometry3d T = truth;
  T.translation() += offset_m;
  T.linear() = truth.linear() * Eigen::AngleAxisd(angle_deg / vsc::kRadToDeg, axis.normalized()).toRotationMatrix();
  return T;
}

const Eigen::Isometry3d& multiTruth()
{
  static const Eigen::Isometry3d T = readTruth(kData + "/multi_truth.yaml");
  return T;
}
const Eigen::Isometry3d& norobotTruth()
{
  static const Eigen::Isometry3d T = readTruth(kData + "/norobot_truth.yaml");
  return T;
}

// About 4 cm and 3 deg away from the truth of the multi set.
std::string multiGuess()
{
  return xyzRpyText(perturbed(multiTruth(), {0.025, -0.02, 0.02}, 3.0, {0.3, -1.0, 0.5}));
}

std::string data(const std::string& name) { return kData + "/" + name; }

// A good single-frame command line; `extra` is appended.
std::vector<std::string> goodArgs(const std::vector<std::string>& extra = {})
{
  std::vector<std::string> a = {"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"),
                                "--initial", multiGuess(), "--json"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

// Fields of a PCD header (the text lines before DATA, and the DATA line).
std::map<std::string, std::string> pcdHeader(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  std::map<std::string, std::string> h;
  std::string line;
  while (std::getline(in, line))
  {
    if (line.empty() || line[0] == '#')
      continue;
    const auto space = line.find(' ');
    const std::string key = line.substr(0, space);
    h[key] = space == std::string::npos ? "" : line.substr(space + 1);
    if (key == "DATA")
      break;
  }
  return h;
}

const char* kJointsNoHeader =
    "name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b, joint_t]\n"
    "position: [0.3, 0.4, 0.2, 0.6, 0.3, -0.5, 0.2]\n";

// ---- a good run -------------------------------------------------------------------------------------------

void expectGoodRun(const RunResult& r, int frame_count, const Eigen::Isometry3d& truth, double max_mm, double max_deg)
{
  ASSERT_FALSE(r.signaled) << r;
  ASSERT_EQ(r.code, 0) << r;
  Json j;
  ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
  Eigen::Isometry3d pose;
  ASSERT_TRUE(checkContract(j, pose)) << r;
  EXPECT_TRUE(j.get("converged")->b) << r;
  EXPECT_EQ(j.get("frame_count")->number, frame_count) << r;
  EXPECT_FALSE(j.has("reason")) << "a converged result carries no reason\n" << r;
  double rmse = 0, inliers = 0;
  ASSERT_TRUE(finiteNumber(j, "rmse_m", rmse)) << r;
  ASSERT_TRUE(finiteNumber(j, "inlier_ratio", inliers)) << r;
  EXPECT_GT(rmse, 0.0);
  EXPECT_LT(rmse, 0.02) << "RMSE in metres";
  EXPECT_GT(inliers, 0.0);
  EXPECT_LE(inliers, 1.0);
  EXPECT_LT(errorMm(pose, truth), max_mm) << r;
  EXPECT_LT(errorDeg(pose, truth), max_deg) << r;
}

TEST(Calibrate, SingleFrameFromAFewCentimetresOff)
{
  const Eigen::Isometry3d guess = vsc::parseXyzRpy(multiGuess(), "guess");
  // The guess really is a few cm / few deg off, so the test is not trivially passed by echoing it.
  ASSERT_GT(errorMm(guess, multiTruth()), 30.0);
  ASSERT_GT(errorDeg(guess, multiTruth()), 2.5);

  const RunResult r = calibrate(goodArgs());
  expectGoodRun(r, 1, multiTruth(), 3.0, 0.2);
  Json j;
  ASSERT_TRUE(parseJsonObject(r.out, j));
  EXPECT_GT(j.get("time_ms")->get("total")->number, 0.0);
  // The human summary is on stderr, in mm and degrees.
  EXPECT_TRUE(contains(r.err, "converged")) << r;
  EXPECT_TRUE(contains(r.err, " mm")) << r;
  EXPECT_TRUE(contains(r.err, " deg")) << r;
  EXPECT_FALSE(contains(r.err, "NOT converged")) << r;
  EXPECT_LT(r.seconds, 15.0) << r;
}

TEST(Calibrate, ThreeFramesSolvedTogether)
{
  const RunResult r =
      calibrate({"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"), "--frame",
                 data("multi_1.yaml"), data("multi_1.pcd"), "--frame", data("multi_2.yaml"), data("multi_2.pcd"),
                 "--initial", multiGuess(), "--json"});
  expectGoodRun(r, 3, multiTruth(), 3.0, 0.2);
  EXPECT_TRUE(contains(r.err, "3 frame")) << r;
}

TEST(Calibrate, WithoutJsonStdoutStillCarriesThePose)
{
  const std::vector<std::string> args = {"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"),
                                         "--initial", multiGuess()};
  const RunResult r = calibrate(args);
  ASSERT_EQ(r.code, 0) << r;
  EXPECT_TRUE(contains(r.out, "translation")) << r;
  EXPECT_FALSE(contains(r.out, "{")) << "JSON only with --json\n" << r;
}

// Coordinates that a broken driver may send: infinite, and finite but far beyond any depth camera's range
// (1e4 m and more overflowed PCL's voxel grid in the start search and aborted the tool in its kd-tree).
TEST(Calibrate, InfiniteAndHugePointsAreLeftOutWithAWarning)
{
  TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  ASSERT_EQ(pcl::io::loadPCDFile(data("multi_0.pcd"), cloud), 0);
  const float values[] = {std::numeric_limits<float>::infinity(), 1e5f, -2e4f, 1e10f, 1e30f};
  for (std::size_t i = 0; i < 50; ++i)
    cloud[(i * 7919) % cloud.size()].x = values[i % 5];
  ASSERT_EQ(pcl::io::savePCDFileBinary(dir.file("corrupt.pcd"), cloud), 0);
  auto args = [&](const std::string& guess) {
    return std::vector<std::string>{"--urdf", kUrdf, "--frame", data("multi_0.yaml"), dir.file("corrupt.pcd"),
                                    "--initial", guess, "--json"};
  };
  const RunResult near = calibrate(args(multiGuess()));
  expectGoodRun(near, 1, multiTruth(), 3.0, 0.2);
  // (fewer than 50 where a chosen point was NaN already)
  EXPECT_TRUE(contains(near.err, "points with infinite coordinates or beyond 10000 m were left out")) << near;
  EXPECT_TRUE(contains(near.out, "left out")) << "the JSON warnings carry it too\n" << near;
  // 25 cm / 25 deg off: the start hypotheses search the whole cloud.
  const RunResult far = calibrate(args(xyzRpyText(perturbed(multiTruth(), {0.15, 0.15, 0.15}, 25.0, {1.0, -0.5, 0.3}))));
  EXPECT_FALSE(far.signaled) << far;
  EXPECT_TRUE(far.code == 0 || far.code == 3) << far;
}

TEST(Calibrate, HelpExitsZero)
{
  const RunResult r = calibrate({"--help"});
  EXPECT_EQ(r.code, 0) << r;
  EXPECT_TRUE(contains(r.out + r.err, "--initial")) << r;
}

TEST(Tools, HelpGoesToStandardOutputAndExitsZero)
{
  // `tool --help | less` shows the usage; a bad argument prints it on stderr and exits 2.
  for (const std::string tool : {"calibrate", "simulate", "bench", "model_info"})
  {
    const std::string path = std::string(VSC_TOOL_DIR) + "/" + tool;
    const RunResult help = run(path, {"--help"});
    EXPECT_EQ(help.code, 0) << tool << "\n" << help;
    EXPECT_TRUE(contains(help.out, "usage: " + tool)) << tool << "\n" << help;
    const RunResult bad = run(path, {"--no-such-option"});
    EXPECT_EQ(bad.code, 2) << tool << "\n" << bad;
  }
}

TEST(Tools, ModelInfoTakesTheUrdfAsCalibrateDoes)
{
  // `model_info --urdf X`, as calibrate is called, is `model_info X`; a second URDF is an unknown argument.
  const std::string path = std::string(VSC_TOOL_DIR) + "/model_info";
  const RunResult positional = run(path, {kUrdf});
  const RunResult named = run(path, {"--urdf", kUrdf, "--collision"});
  ASSERT_EQ(positional.code, 0) << positional;
  ASSERT_EQ(named.code, 0) << named;
  const auto firstLine = [](const std::string& s) { return s.substr(0, s.find('\n')); };
  EXPECT_TRUE(contains(firstLine(named.out), "robot 'motoman_sia5")) << named;
  EXPECT_EQ(firstLine(named.out), firstLine(positional.out));
  EXPECT_EQ(run(path, {"--urdf", kUrdf, kUrdf}).code, 2);
  EXPECT_EQ(run(path, {"--collision"}).code, 2);
}

// ---- result files and report ----------------------------------------------------------------------------

TEST(Calibrate, OutputWritesYamlLaunchUrdfAndKeepsBackup)
{
  TempDir dir;
  const std::string yaml = dir.file("result.yaml");
  const RunResult first = calibrate(goodArgs({"--output", yaml}));
  ASSERT_EQ(first.code, 0) << first;
  ASSERT_TRUE(fs::is_regular_file(yaml)) << first;
  ASSERT_TRUE(fs::is_regular_file(dir.file("result.launch"))) << first;
  ASSERT_TRUE(fs::is_regular_file(dir.file("result.urdf"))) << first;
  EXPECT_FALSE(fs::exists(yaml + ".bak")) << "no previous file to keep on the first run";

  // The YAML holds the pose that the JSON reported.
  Json j;
  ASSERT_TRUE(parseJsonObject(first.out, j));
  Eigen::Isometry3d json_pose;
  ASSERT_TRUE(checkContract(j, json_pose));
  const vsc::ResultRecord record = vsc::readResultYaml(yaml);
  EXPECT_TRUE(record.converged);
  EXPECT_EQ(record.frame_count, 1);
  EXPECT_EQ(record.parent_frame, "base_link");
  EXPECT_LT(errorMm(record.T_parent_child, json_pose), 1e-3);
  EXPECT_LT(errorDeg(record.T_parent_child, json_pose), 1e-4);
  EXPECT_LT(errorMm(record.T_parent_child, multiTruth()), 3.0);

  const std::string launch = readText(dir.file("result.launch"));
  EXPECT_TRUE(contains(launch, "type=\"publish_result\"")) << launch;
  EXPECT_TRUE(contains(launch, "$(dirname)/result.yaml")) << launch;
  EXPECT_TRUE(contains(launch, "base_link")) << launch;
  const std::string urdf = readText(dir.file("result.urdf"));
  EXPECT_TRUE(contains(urdf, "<joint")) << urdf;
  EXPECT_TRUE(contains(urdf, "<origin")) << urdf;

  const std::string first_yaml = readText(yaml);
  const RunResult second = calibrate(goodArgs({"--output", yaml}));
  ASSERT_EQ(second.code, 0) << second;
  ASSERT_TRUE(fs::is_regular_file(yaml + ".bak")) << second;
  EXPECT_EQ(readText(yaml + ".bak"), first_yaml) << "the backup is the previous result";
  EXPECT_TRUE(fs::is_regular_file(yaml));
  // No temporary files are left behind.
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(dir.path()))
    files += e.is_regular_file();
  EXPECT_LE(files, 6u) << "expected result.{yaml,launch,urdf} and backups only";
}

// With the joint offsets estimated, --output also writes them and the corrected joint origins. The fixtures'
// joint states are given with joint_l and joint_u reported 0.3 and 0.25 deg short: those offsets, where estimated,
// come back within their sigmas, and every other joint is held at 0 or estimated near 0.
TEST(Calibrate, OutputWritesJointOffsetsWhenTheyAreEstimated)
{
  TempDir dir;
  const std::string params = dir.file("joints.yaml"), yaml = dir.file("cal.yaml");
  std::ofstream(params) << "estimate_joint_offsets: true\n";
  const std::map<std::string, double> offsets = {{"joint_l", 0.3 * vsc::kDegToRad}, {"joint_u", 0.25 * vsc::kDegToRad}};
  std::vector<std::string> args = {"--urdf", kUrdf};
  for (const char* stem : {"multi_0", "multi_1", "multi_2"})
  {
    YAML::Node joints = YAML::LoadFile(data(std::string(stem) + ".yaml"));
    for (std::size_t i = 0; i < joints["name"].size(); ++i)
    {
      const auto it = offsets.find(joints["name"][i].as<std::string>());
      if (it != offsets.end())
        joints["position"][i] = joints["position"][i].as<double>() - it->second;
    }
    const std::string file = dir.file(std::string(stem) + ".yaml");
    std::ofstream(file) << joints;
    args.insert(args.end(), {"--frame", file, data(std::string(stem) + ".pcd")});
  }
  args.insert(args.end(), {"--initial", multiGuess(), "--params", params, "--output", yaml});
  const RunResult r = calibrate(args);
  ASSERT_EQ(r.code, 0) << r;
  EXPECT_TRUE(contains(r.err, ".joint_offsets.yaml, .joints.urdf")) << r;
  const YAML::Node estimates = YAML::LoadFile(dir.file("cal.joint_offsets.yaml"))["joint_offsets"];
  const std::string urdf = readText(dir.file("cal.joints.urdf"));
  ASSERT_EQ(estimates.size(), 7u) << "every active joint of the SIA5";
  int estimated = 0;
  for (const auto& j : estimates)
  {
    const std::string name = j.first.as<std::string>();
    const bool observed = j.second["estimated"].as<bool>();
    estimated += observed ? 1 : 0;
    EXPECT_EQ(contains(urdf, "<joint name=\"" + name + "\">"), observed) << name << "\n" << urdf;
    const double truth = offsets.count(name) ? offsets.at(name) : 0.0;
    if (observed)
      EXPECT_LT(std::abs(j.second["value"].as<double>() - truth), 3.0 * j.second["sigma"].as<double>() + 2e-4)
          << name << " " << r;
    else
      EXPECT_EQ(j.second["value"].as<double>(), 0.0) << name;
  }
  EXPECT_GT(estimated, 0);
  // Without the estimation, none of them.
  const RunResult plain = calibrate(goodArgs({"--output", dir.file("plain.yaml")}));
  ASSERT_EQ(plain.code, 0) << plain;
  EXPECT_FALSE(fs::exists(dir.file("plain.joint_offsets.yaml")));
  EXPECT_FALSE(fs::exists(dir.file("plain.joints.urdf")));
}

TEST(Calibrate, ChildFrameNamesTheCloudFrameInTheOutputFiles)
{
  TempDir dir;
  const std::string yaml = dir.file("named.yaml");
  const RunResult r = calibrate(goodArgs({"--output", yaml, "--child-frame", "kinect2_ir_optical_frame"}));
  ASSERT_EQ(r.code, 0) << r;
  EXPECT_EQ(vsc::readResultYaml(yaml).child_frame, "kinect2_ir_optical_frame");
  EXPECT_TRUE(contains(readText(dir.file("named.launch")), "kinect2_ir_optical_frame"));
  EXPECT_TRUE(contains(readText(dir.file("named.urdf")), "kinect2_ir_optical_frame"));
  for (const std::string bad : {"", "two words", "a<b"})
  {
    const RunResult b = calibrate(goodArgs({"--output", dir.file("bad.yaml"), "--child-frame", bad}));
    EXPECT_EQ(b.code, 2) << "'" << bad << "': " << b;
    EXPECT_TRUE(contains(b.err, "--child-frame")) << b;
    EXPECT_FALSE(fs::exists(dir.file("bad.yaml")));
  }
  const RunResult alone = calibrate(goodArgs({"--child-frame", "kinect2_ir_optical_frame"}));
  EXPECT_EQ(alone.code, 2) << alone;
  EXPECT_TRUE(contains(alone.err, "--output")) << alone;
}

TEST(Calibrate, ReportWritesPngImages)
{
  TempDir dir;
  const std::string report = dir.file("report");  // does not exist yet: the tool creates it
  const RunResult r = calibrate(goodArgs({"--report", report}));
  ASSERT_EQ(r.code, 0) << r;
  ASSERT_TRUE(fs::is_directory(report)) << r;
  std::size_t pngs = 0;
  for (const auto& e : fs::directory_iterator(report))
  {
    if (e.path().extension() != ".png")
      continue;
    ++pngs;
    const std::string bytes = readText(e.path().string());
    ASSERT_GE(bytes.size(), 8u) << e.path();
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << e.path() << " has no PNG signature";
    EXPECT_GT(bytes.size(), 2000u) << e.path() << " is suspiciously small";
    EXPECT_EQ(bytes.substr(12, 4), "IHDR") << e.path();
  }
  EXPECT_GE(pngs, 2u) << "before and after images\n" << r;
}

TEST(Calibrate, ReportPathThatIsAFileIsBadInput)
{
  TempDir dir;
  writeFile(dir.file("taken"), "x");
  const RunResult r = calibrate(goodArgs({"--report", dir.file("taken")}));
  EXPECT_EQ(r.code, 2) << r;
  EXPECT_TRUE(contains(r.err, "taken")) << r;
}

// ---- joint-state formats ----------------------------------------------------------------------------------

TEST(Calibrate, JointsFileFormats)
{
  // The fixtures are `rostopic echo` output, with header: and a trailing ---.
  const std::string fixture = readText(data("multi_0.yaml"));
  ASSERT_TRUE(contains(fixture, "header:"));
  ASSERT_TRUE(contains(fixture, "\n---"));

  TempDir dir;
  // Plain lists, no header, no ---.
  writeFile(dir.file("plain.yaml"), kJointsNoHeader);
  // `rostopic echo` without -n 1: several messages; the first is used.
  writeFile(dir.file("stream.yaml"), fixture + "header:\n  seq: 1\nname: [joint_s]\nposition: [9.0]\n---\n");
  for (const std::string name : {"plain.yaml", "stream.yaml"})
  {
    const RunResult r = calibrate({"--urdf", kUrdf, "--frame", dir.file(name), data("multi_0.pcd"), "--initial",
                                   multiGuess(), "--json"});
    SCOPED_TRACE(name);
    expectGoodRun(r, 1, multiTruth(), 3.0, 0.2);
  }
}

// ---- bad input: exit 2, and the message names the input ----------------------------------------------------

void expectBadInput(const RunResult& r, const std::vector<std::string>& named)
{
  EXPECT_FALSE(r.signaled) << r;
  EXPECT_EQ(r.code, 2) << r;
  for (const auto& n : named)
    EXPECT_TRUE(contains(r.err, n)) << "stderr should name '" << n << "'\n" << r;
  EXPECT_TRUE(r.out.empty()) << "nothing on stdout for bad input\n" << r;
  EXPECT_LT(r.seconds, 10.0) << "bad input is found before any heavy work\n" << r;
}

RunResult calibrateCloud(const std::string& pcd)
{
  return calibrate({"--urdf", kUrdf, "--frame", data("multi_0.yaml"), pcd, "--initial", multiGuess(), "--json"});
}

RunResult calibrateJoints(const std::string& joints)
{
  return calibrate({"--urdf", kUrdf, "--frame", joints, data("multi_0.pcd"), "--initial", multiGuess(), "--json"});
}

TEST(CalibrateBadInput, MissingCloud)
{
  TempDir dir;
  expectBadInput(calibrateCloud(dir.file("no_such_cloud.pcd")), {"no_such_cloud.pcd"});
}

TEST(CalibrateBadInput, CloudIsADirectory)
{
  TempDir dir;
  fs::create_directories(dir.file("dir.pcd"));
  expectBadInput(calibrateCloud(dir.file("dir.pcd")), {"dir.pcd"});
}

TEST(CalibrateBadInput, UnreadableCloud)
{
  TempDir dir;
  writeFile(dir.file("garbage.pcd"), "this is not a point cloud\n\x01\x02\x03 at all\n");
  expectBadInput(calibrateCloud(dir.file("garbage.pcd")), {"garbage.pcd"});
}

TEST(CalibrateBadInput, TruncatedBinaryCloud)
{
  TempDir dir;
  // A binary header promising 1000 points, with only a few bytes of data.
  writeFile(dir.file("truncated.pcd"),
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1000\nHEIGHT 1\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1000\nDATA binary\n0123456789");
  expectBadInput(calibrateCloud(dir.file("truncated.pcd")), {"truncated.pcd"});
}

TEST(CalibrateBadInput, MalformedClouds)
{
  TempDir dir;
  const std::string header = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 5\nHEIGHT 1\n"
                             "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 5\n";
  const std::string fixture = readText(data("multi_0.pcd"));
  ASSERT_GT(fixture.size(), 4000u);
  const std::vector<std::pair<std::string, std::string>> files = {
      {"no_data_line.pcd", header},
      {"words.pcd", header + "DATA ascii\nfoo bar baz\n1 2\n"},
      {"bad_compressed.pcd",
       header + "DATA binary_compressed\n" + std::string("\x05\x00\x00\x00\xff\xff\x00\x00" "abc", 11)},
      {"cut_fixture.pcd", fixture.substr(0, 2000)},
      {"sizes.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 5\nHEIGHT 1\nPOINTS 5\n"
                    "DATA ascii\n1 2 3\n"},
      {"integers.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE I I I\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
                       "DATA ascii\n1 2 3\n"},
  };
  for (const auto& f : files)
  {
    SCOPED_TRACE(f.first);
    writeFile(dir.file(f.first), f.second);
    expectBadInput(calibrateCloud(dir.file(f.first)), {f.first});
  }
}

// x y z of double precision (SIZE 8, as Open3D's tensor API and PDAL write them), another field between them: the
// same cloud, so the same result as the fixture's float copy.
// Two runs that must end at the same pose (to 1e-6 mm and 1e-6 deg).
void expectSamePose(const RunResult& a, const RunResult& b)
{
  Json ja, jb;
  ASSERT_TRUE(parseJsonObject(a.out, ja)) << a;
  ASSERT_TRUE(parseJsonObject(b.out, jb)) << b;
  Eigen::Isometry3d pose_a, pose_b;
  ASSERT_TRUE(checkContract(ja, pose_a)) << a;
  ASSERT_TRUE(checkContract(jb, pose_b)) << b;
  EXPECT_LT(errorMm(pose_a, pose_b), 1e-6);
  EXPECT_LT(errorDeg(pose_a, pose_b), 1e-6);
}

TEST(Calibrate, DoublePrecisionPcdCalibratesLikeItsFloatCopy)
{
  TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  ASSERT_EQ(pcl::io::loadPCDFile(data("multi_0.pcd"), cloud), 0);
  pcl::PCLPointCloud2 blob;
  blob.width = cloud.width;
  blob.height = cloud.height;
  auto field = [](const char* name, std::uint32_t offset, std::uint8_t type) {
    pcl::PCLPointField f;
    f.name = name;
    f.offset = offset;
    f.datatype = type;
    f.count = 1;
    return f;
  };
  blob.fields = {field("x", 0, pcl::PCLPointField::FLOAT64), field("y", 8, pcl::PCLPointField::FLOAT64),
                 field("intensity", 16, pcl::PCLPointField::FLOAT32), field("z", 20, pcl::PCLPointField::FLOAT64)};
  blob.point_step = 28;
  blob.row_step = blob.point_step * blob.width;
  blob.data.resize(static_cast<std::size_t>(blob.row_step) * blob.height);
  for (std::size_t i = 0; i < cloud.size(); ++i)
  {
    const double x = cloud[i].x, y = cloud[i].y, z = cloud[i].z;
    const float intensity = 1.0f;
    std::uint8_t* p = blob.data.data() + i * blob.point_step;
    std::memcpy(p, &x, 8);
    std::memcpy(p + 8, &y, 8);
    std::memcpy(p + 16, &intensity, 4);
    std::memcpy(p + 20, &z, 8);
  }
  ASSERT_EQ(pcl::io::savePCDFile(dir.file("doubles.pcd"), blob, Eigen::Vector4f::Zero(),
                                 Eigen::Quaternionf::Identity(), true),
            0);
  ASSERT_TRUE(contains(readText(dir.file("doubles.pcd")), "SIZE 8 8 4 8"));
  const RunResult with_doubles = calibrateCloud(dir.file("doubles.pcd"));
  const RunResult with_floats = calibrateCloud(data("multi_0.pcd"));
  expectGoodRun(with_doubles, 1, multiTruth(), 3.0, 0.2);
  expectSamePose(with_doubles, with_floats);
}

TEST(CalibrateBadInput, EmptyCloudFile)
{
  TempDir dir;
  writeFile(dir.file("empty.pcd"), "");
  expectBadInput(calibrateCloud(dir.file("empty.pcd")), {"empty.pcd"});
}

TEST(CalibrateBadInput, CloudWithNoPoints)
{
  TempDir dir;
  writeFile(dir.file("zero.pcd"),
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\nHEIGHT 1\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n");
  expectBadInput(calibrateCloud(dir.file("zero.pcd")), {"zero.pcd"});
}

TEST(CalibrateBadInput, CloudWithoutXyz)
{
  TempDir dir;
  writeFile(dir.file("intensity.pcd"),
            "VERSION 0.7\nFIELDS intensity\nSIZE 4\nTYPE F\nCOUNT 1\nWIDTH 3\nHEIGHT 1\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n1.0\n2.0\n3.0\n");
  expectBadInput(calibrateCloud(dir.file("intensity.pcd")), {"intensity.pcd", "x y z"});
}

TEST(CalibrateBadInput, CloudOfNaNs)
{
  TempDir dir;
  writeFile(dir.file("nan.pcd"),
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 2\n"
            "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA ascii\nnan nan nan\nnan nan nan\nnan nan nan\nnan nan nan\n");
  expectBadInput(calibrateCloud(dir.file("nan.pcd")), {"nan.pcd"});
}

TEST(CalibrateBadInput, UnknownJointName)
{
  TempDir dir;
  writeFile(dir.file("alien.yaml"),
            "name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b, joint_zz]\n"
            "position: [0.3, 0.4, 0.2, 0.6, 0.3, -0.5, 0.2]\n");
  expectBadInput(calibrateJoints(dir.file("alien.yaml")), {"alien.yaml", "joint_zz"});
}

TEST(CalibrateBadInput, NamesAndPositionsOfDifferentLengths)
{
  TempDir dir;
  writeFile(dir.file("lengths.yaml"),
            "name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b, joint_t]\n"
            "position: [0.3, 0.4, 0.2, 0.6, 0.3, -0.5]\n");
  expectBadInput(calibrateJoints(dir.file("lengths.yaml")), {"lengths.yaml"});
}

TEST(CalibrateBadInput, JointMissingFromJointsFile)
{
  TempDir dir;
  writeFile(dir.file("short.yaml"),
            "name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b]\n"
            "position: [0.3, 0.4, 0.2, 0.6, 0.3, -0.5]\n");
  expectBadInput(calibrateJoints(dir.file("short.yaml")), {"short.yaml", "joint_t", "--missing-joint"});
}

TEST(Calibrate, AMissingJointTakesItsGivenPositionWhereTheJointsFileLacksIt)
{
  TempDir dir;
  writeFile(dir.file("short.yaml"),
            "name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b]\n"
            "position: [0.3, 0.4, 0.2, 0.6, 0.3, -0.5]\n");
  const std::vector<std::string> args = {"--urdf", kUrdf, "--frame", dir.file("short.yaml"), data("multi_0.pcd"),
                                         "--initial", multiGuess(), "--json"};
  std::vector<std::string> given = args;
  given.insert(given.end(), {"--missing-joint", "joint_t=0.2"});  // multi_0's own joint_t
  expectGoodRun(calibrate(given), 1, multiTruth(), 3.0, 0.2);
  // A file that has the joint keeps its own position: a wrong given one changes nothing.
  std::vector<std::string> full = {"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"),
                                   "--initial", multiGuess(), "--json"};
  const auto translation = [](const RunResult& r) {
    const std::size_t at = r.out.find("\"translation\"");
    return at == std::string::npos ? std::string() : r.out.substr(at, r.out.find(']', at) - at);
  };
  const RunResult own = calibrate(full);
  full.insert(full.end(), {"--missing-joint", "joint_t=1.5"});
  const RunResult with_given = calibrate(full);
  ASSERT_FALSE(translation(own).empty()) << own;
  EXPECT_EQ(translation(with_given), translation(own)) << with_given;
  // Not a moving joint of the robot, or not NAME=POSITION: bad input that names it.
  given = args;
  given.insert(given.end(), {"--missing-joint", "finger_joint=0"});
  expectBadInput(calibrate(given), {"--missing-joint", "finger_joint"});
  given = args;
  given.insert(given.end(), {"--missing-joint", "joint_t"});
  expectBadInput(calibrate(given), {"--missing-joint", "NAME=POSITION"});
}

TEST(CalibrateBadInput, JointsFileWithoutLists)
{
  TempDir dir;
  writeFile(dir.file("nolists.yaml"), "header:\n  seq: 0\nvelocity: []\n---\n");
  expectBadInput(calibrateJoints(dir.file("nolists.yaml")), {"nolists.yaml"});
}

TEST(CalibrateBadInput, MissingJointsFile)
{
  TempDir dir;
  expectBadInput(calibrateJoints(dir.file("no_such_joints.yaml")), {"no_such_joints.yaml"});
}

TEST(YamlText, TheFlowColonThatOldYamlCppLoopsOnIsFoundAndNothingElse)
{
  // yaml-cpp before 0.7 (Ubuntu 20.04: 0.6.2) loops without end on these, allocating as it goes.
  EXPECT_EQ(vsc::yamlParserHangAt("position: [0.3, 0.:]\n"), "line 1, column 19");
  for (const std::string hang : {"[:]", "[a, b:]", "{:", "[:", "{a:]", "x:\n  - [[a:]]\n", "[a :]"})
    EXPECT_FALSE(vsc::yamlParserHangAt(hang).empty()) << hang;
  for (const std::string fine : {"[a: ]", "{a:}", "[a:, b]", "[1:2]", "x: 'a:]'", "x: \"[a:]\"", "# [a:]\nx: 1",
                                 "x: 1 # [a:]", "url: http://host:80/", "x: ':'", "x: [\"a:\", 'it''s:']", "x: a:",
                                 "name: [joint_s, joint_l]\nposition: [0.1, -0.2]\n"})
    EXPECT_EQ(vsc::yamlParserHangAt(fine), "") << fine;
}

TEST(CalibrateBadInput, YamlThatOldYamlCppLoopsOnIsAnInputErrorOnEveryRelease)
{
  TempDir dir;
  writeFile(dir.file("colon.yaml"), "name: [joint_s, joint_l, joint_e, joint_u, joint_r, joint_b, joint_t]\n"
                                    "position: [0.3, 0.2, 0.2, 0.6, 0.3, 0.1, 0.:]\n");
  expectBadInput(calibrateJoints(dir.file("colon.yaml")), {"colon.yaml", "line 2, column 44"});
  writeFile(dir.file("params.yaml"), "correspondence_schedule_m: [0.15, 0.06:]\n");
  expectBadInput(calibrate(goodArgs({"--params", dir.file("params.yaml")})), {"params.yaml", "line 1"});
  writeFile(dir.file("info.yaml"), "image_width: 512\nimage_height: 424\ncamera_matrix: {rows: 3, cols: 3, data:");
  expectBadInput(calibrate(goodArgs({"--camera-info", dir.file("info.yaml")})), {"info.yaml", "line 3"});
}

TEST(CalibrateBadInput, MalformedInitial)
{
  const std::vector<std::string> bad = {"1.5 0.6 0.9 -1.9 0", "1.5 0.6 0.9 -1.9 0 two", "guess", "",
                                        "1 2 3 4 5 6 7", "1 2 3 nan 5 6"};
  for (const auto& initial : bad)
  {
    SCOPED_TRACE("--initial \"" + initial + "\"");
    expectBadInput(calibrate({"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"), "--initial",
                              initial, "--json"}),
                   {"--initial"});
  }
}

TEST(CalibrateBadInput, MissingInitial)
{
  expectBadInput(calibrate({"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"), "--json"}),
                 {"--initial"});
  // The option at the end of the line, without its value.
  expectBadInput(
      calibrate({"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"), "--json", "--initial"}),
      {"--initial"});
}

TEST(CalibrateBadInput, UnknownParamsKey)
{
  TempDir dir;
  writeFile(dir.file("params.yaml"), "voxel_leaf_m: 0.01\nvoxel_leef_m: 0.02\n");
  expectBadInput(calibrate(goodArgs({"--params", dir.file("params.yaml")})), {"voxel_leef_m", "params.yaml"});
}

TEST(CalibrateBadInput, ParamOutOfRange)
{
  TempDir dir;
  writeFile(dir.file("range.yaml"), "trim_ratio: 7.5\n");
  expectBadInput(calibrate(goodArgs({"--params", dir.file("range.yaml")})), {"trim_ratio", "range.yaml"});
}

TEST(CalibrateBadInput, ParamOfWrongKind)
{
  TempDir dir;
  writeFile(dir.file("kind.yaml"), "icp_method: sideways\n");
  expectBadInput(calibrate(goodArgs({"--params", dir.file("kind.yaml")})), {"icp_method"});
  writeFile(dir.file("word.yaml"), "max_rescans: lots\n");
  expectBadInput(calibrate(goodArgs({"--params", dir.file("word.yaml")})), {"max_rescans"});
}

TEST(CalibrateBadInput, MissingParamsFile)
{
  TempDir dir;
  expectBadInput(calibrate(goodArgs({"--params", dir.file("no_such_params.yaml")})), {"no_such_params.yaml"});
}

TEST(CalibrateBadInput, GoodParamsFileIsAccepted)
{
  // The same runs as above, with valid values, do not fail: the errors above come from the values.
  TempDir dir;
  writeFile(dir.file("ok.yaml"), "voxel_leaf_m: 0.01\ntrim_ratio: 0.9\nicp_method: point_to_plane\n");
  const RunResult r = calibrate(goodArgs({"--params", dir.file("ok.yaml")}));
  EXPECT_EQ(r.code, 0) << r;
}

TEST(CalibrateBadInput, MissingUrdf)
{
  TempDir dir;
  expectBadInput(calibrate({"--urdf", dir.file("no_such_robot.urdf"), "--frame", data("multi_0.yaml"),
                            data("multi_0.pcd"), "--initial", multiGuess(), "--json"}),
                 {"no_such_robot.urdf"});
}

TEST(CalibrateBadInput, UrdfThatIsNotUrdf)
{
  TempDir dir;
  writeFile(dir.file("broken.urdf"), "<robot name='x'><link name='a'/><joint name='j'");
  expectBadInput(calibrate({"--urdf", dir.file("broken.urdf"), "--frame", data("multi_0.yaml"), data("multi_0.pcd"),
                            "--initial", multiGuess(), "--json"}),
                 {"broken.urdf"});
}

TEST(CalibrateBadInput, UnknownBaseFrame)
{
  expectBadInput(calibrate(goodArgs({"--base-frame", "no_such_link"})), {"no_such_link"});
}

TEST(CalibrateBadInput, UnknownArgument)
{
  expectBadInput(calibrate(goodArgs({"--frobnicate"})), {"--frobnicate"});
}

TEST(CalibrateBadInput, FrameWithoutCloud)
{
  expectBadInput(calibrate({"--urdf", kUrdf, "--initial", multiGuess(), "--json", "--frame", data("multi_0.yaml")}),
                 {"--frame"});
}

TEST(CalibrateBadInput, NoFrameOrNoUrdf)
{
  expectBadInput(calibrate({"--urdf", kUrdf, "--initial", multiGuess(), "--json"}), {"--frame"});
  expectBadInput(
      calibrate({"--frame", data("multi_0.yaml"), data("multi_0.pcd"), "--initial", multiGuess(), "--json"}),
      {"--urdf"});
}

TEST(CalibrateBadInput, BagArguments)
{
  TempDir dir;
  // No such bag, a file that is not a bag, and a bag beside PCD frames or an initial frame without a bag.
  expectBadInput(calibrate({"--urdf", kUrdf, "--bag", dir.file("none.bag"), "--initial", multiGuess()}), {"none.bag"});
  writeFile(dir.file("text.bag"), "not a bag\n");
  expectBadInput(calibrate({"--urdf", kUrdf, "--bag", dir.file("text.bag"), "--initial", multiGuess()}), {"text.bag"});
  expectBadInput(calibrate({"--urdf", kUrdf, "--bag", dir.file("text.bag"), "--frame", data("multi_0.yaml"),
                            data("multi_0.pcd"), "--initial", multiGuess()}),
                 {"--bag"});
  expectBadInput(calibrate(goodArgs({"--initial-frame", "camera_mount"})), {"--initial-frame"});
  expectBadInput(calibrate({"--urdf", kUrdf, "--bag", dir.file("text.bag")}), {"--initial"});
  expectBadInput(calibrate({"--urdf", kUrdf, "--bag", dir.file("text.bag"), "--initial", multiGuess(), "--frames", "0"}),
                 {"--frames"});
}

// ---- intrinsics: --camera-info, the fit from the organized cloud, the defaults -----------------------------

const vsc::CameraIntrinsics& zedIntrinsics()
{
  static const vsc::CameraIntrinsics K = [] {
    vsc::CameraIntrinsics k;
    k.width = 960;
    k.height = 540;
    k.fx = k.fy = 534.6265;
    k.cx = 478.0846;
    k.cy = 260.9944;
    return k;
  }();
  return K;
}

std::string cameraInfoText(const vsc::CameraIntrinsics& K)
{
  std::ostringstream o;
  o.precision(12);
  o << "image_width: " << K.width << "\nimage_height: " << K.height << "\ncamera_name: test\ncamera_matrix:\n"
    << "  rows: 3\n  cols: 3\n  data: [" << K.fx << ", 0, " << K.cx << ", 0, " << K.fy << ", " << K.cy << ", 0, 0, 1]\n"
    << "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n"
    << "projection_matrix:\n  rows: 3\n  cols: 4\n  data: [" << K.fx << ", 0, " << K.cx << ", 0, 0, " << K.fy << ", "
    << K.cy << ", 0, 0, 0, 1, 0]\n";
  return o.str();
}

// The multi_0 scene seen by a ZED at the multi fixtures' camera pose, noise on: an organized 960x540 PCD.
std::string writeZedCloud(const TempDir& dir)
{
  const std::string path = dir.file("zed_0.pcd");
  vsc::KinectSimulator sim(*vsc_test::sia5(), vsc::CellSettings(), vsc::KinectNoiseSettings(), zedIntrinsics());
  const vsc::SimulatedFrame frame = sim.render(vsc::loadJointsYaml(data("multi_0.yaml")), multiTruth(), 21);
  if (pcl::io::savePCDFileBinaryCompressed(path, *frame.cloud) != 0)
    throw std::runtime_error("cannot write " + path);
  return path;
}

// The finite points of a PCD, written as an unorganized cloud.
std::string writeUnorganized(const std::string& organized_pcd, const std::string& path)
{
  const auto cloud = vsc::loadCloudPcd(organized_pcd);
  pcl::PointCloud<pcl::PointXYZ> out;
  for (const auto& p : *cloud)
    if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))
      out.push_back(p);
  if (pcl::io::savePCDFileBinaryCompressed(path, out) != 0)
    throw std::runtime_error("cannot write " + path);
  return path;
}

const Json& intrinsicsOf(const Json& j)
{
  static const Json none;
  const Json* k = j.get("intrinsics");
  return k && k->type == Json::Type::Object ? *k : none;
}

// A good run of one frame, on the multi fixtures' truth within max_mm and max_deg, whose intrinsics came from `source`;
// its JSON goes to `j`.
void expectGoodRunWithIntrinsics(const RunResult& r, const std::string& source, Json& j, double max_mm = 3.0,
                                 double max_deg = 0.2)
{
  expectGoodRun(r, 1, multiTruth(), max_mm, max_deg);
  ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
  ASSERT_TRUE(intrinsicsOf(j).has("source")) << r;
  EXPECT_EQ(intrinsicsOf(j).get("source")->text, source) << r;
}

TEST(CalibrateIntrinsics, WithoutCameraInfoTheyAreFittedFromTheOrganizedCloud)
{
  const RunResult r = calibrate(goodArgs());
  Json j;
  ASSERT_NO_FATAL_FAILURE(expectGoodRunWithIntrinsics(r, "fitted", j));
  const Json& k = intrinsicsOf(j);
  EXPECT_EQ(k.get("width")->number, 512);
  EXPECT_EQ(k.get("height")->number, 424);
  EXPECT_NEAR(k.get("fx")->number, 365.5, 0.5);
  EXPECT_NEAR(k.get("cy")->number, 207.5, 0.5);
  EXPECT_LT(k.get("fit_rms_px")->number, 1.0);
  EXPECT_TRUE(contains(r.err, "fitted from the organized cloud '" + data("multi_0.pcd") + "'")) << r;
  EXPECT_TRUE(contains(r.err, "--camera-info")) << "the summary says how to give the intrinsics\n" << r;
}

TEST(CalibrateIntrinsics, CameraInfoFileIsUsed)
{
  TempDir dir;
  const std::string info = dir.file("kinect_sd.yaml");
  writeFile(info, cameraInfoText(vsc::CameraIntrinsics()));
  const RunResult r = calibrate(goodArgs({"--camera-info", info}));
  Json j;
  ASSERT_NO_FATAL_FAILURE(expectGoodRunWithIntrinsics(r, "camera_info", j));
  const Json& k = intrinsicsOf(j);
  EXPECT_TRUE(contains(k.get("origin")->text, info)) << r;
  EXPECT_EQ(k.get("fx")->number, 365.5);
  EXPECT_FALSE(k.has("fit_rms_px"));
  EXPECT_TRUE(contains(r.err, info)) << r;
}

TEST(CalibrateIntrinsics, ZedCloudWithFittedIntrinsicsAndWithItsCameraInfo)
{
  TempDir dir;
  const std::string pcd = writeZedCloud(dir), info = dir.file("zed.yaml");
  writeFile(info, cameraInfoText(zedIntrinsics()));
  for (const bool given : {false, true})
  {
    SCOPED_TRACE(given ? "--camera-info" : "fitted");
    std::vector<std::string> args = {"--urdf", kUrdf, "--frame", data("multi_0.yaml"), pcd,
                                     "--initial", multiGuess(), "--json"};
    if (given)
      args.insert(args.end(), {"--camera-info", info});
    const RunResult r = calibrate(args);
    Json j;
    ASSERT_NO_FATAL_FAILURE(expectGoodRunWithIntrinsics(r, given ? "camera_info" : "fitted", j));
    const Json& k = intrinsicsOf(j);
    EXPECT_EQ(k.get("width")->number, 960);
    EXPECT_NEAR(k.get("fx")->number, zedIntrinsics().fx, 0.2);
    EXPECT_NEAR(k.get("cx")->number, zedIntrinsics().cx, 0.2);
  }
}

TEST(CalibrateIntrinsics, UnorganizedKinectCloudUsesTheKinectDefaults)
{
  TempDir dir;
  const std::string pcd = writeUnorganized(data("multi_0.pcd"), dir.file("loose.pcd"));
  const RunResult r = calibrateCloud(pcd);
  Json j;
  ASSERT_NO_FATAL_FAILURE(expectGoodRunWithIntrinsics(r, "default", j, 5.0, 0.3));
  EXPECT_TRUE(contains(r.err, "unorganized")) << r;
  EXPECT_TRUE(contains(r.err, "Kinect V2")) << r;
  // Its points fill the defaults' pixels, so it is solved as an image: with the predicted uncertainty.
  ASSERT_TRUE(intrinsicsOf(j).has("placed_on_pixels")) << r;
  EXPECT_TRUE(intrinsicsOf(j).get("placed_on_pixels")->b);
  EXPECT_TRUE(j.has("uncertainty")) << r;
}

// A cloud made from a depth image, saved without its invalid pixels (as PCD writers and many drivers do): its rays
// give the pixel grid back, and it calibrates exactly as the organized cloud does.
TEST(CalibrateIntrinsics, UnorganizedDepthImageCalibratesAsTheImage)
{
  TempDir dir;
  const std::string organized = dir.file("zed_rays.pcd");
  {
    auto cloud = vsc::loadCloudPcd(writeZedCloud(dir));
    vsc_test::putPointsOnTheirRays(*cloud, zedIntrinsics());
    ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(organized, *cloud), 0);
  }
  const std::string loose = writeUnorganized(organized, dir.file("zed_rays_loose.pcd"));
  const RunResult a = calibrateCloud(organized), b = calibrateCloud(loose);
  Json ja, jb;
  ASSERT_NO_FATAL_FAILURE(expectGoodRunWithIntrinsics(a, "fitted", ja));
  ASSERT_NO_FATAL_FAILURE(expectGoodRunWithIntrinsics(b, "fitted", jb));
  expectSamePose(a, b);
  const Json& k = intrinsicsOf(jb);
  EXPECT_NEAR(k.get("fx")->number, zedIntrinsics().fx, 0.01);
  ASSERT_TRUE(k.has("placed_on_pixels")) << b;
  EXPECT_TRUE(jb.has("uncertainty")) << b;
  EXPECT_TRUE(contains(b.err, "pixel grid")) << b;
}

TEST(CalibrateIntrinsics, UnorganizedCloudOfAWiderCameraGetsACameraOfItsOwnSpacing)
{
  // The Kinect V2 defaults do not cover it, and its rays lie on no grid: a camera of its points' spacing does.
  TempDir dir;
  const std::string pcd = writeUnorganized(writeZedCloud(dir), dir.file("zed_loose.pcd"));
  const RunResult r = calibrateCloud(pcd);
  Json j;
  ASSERT_NO_FATAL_FAILURE(expectGoodRunWithIntrinsics(r, "covering", j));
  const Json& k = intrinsicsOf(j);
  EXPECT_GT(k.get("fx")->number, 0.65 * zedIntrinsics().fx) << r;
  EXPECT_LT(k.get("fx")->number, 1.1 * zedIntrinsics().fx) << r;
  EXPECT_TRUE(k.has("placed_on_pixels")) << r;
  EXPECT_TRUE(j.has("uncertainty")) << r;
  EXPECT_TRUE(contains(r.err, "--camera-info")) << "the summary says how to give the intrinsics\n" << r;
}

TEST(CalibrateBadInput, CameraInfoSizeDisagreesWithTheCloud)
{
  TempDir dir;
  const std::string info = dir.file("zed.yaml");
  writeFile(info, cameraInfoText(zedIntrinsics()));
  expectBadInput(calibrate(goodArgs({"--camera-info", info})), {"960x540", "512x424", info, data("multi_0.pcd")});
}

// The Kinect's size, but intrinsics that put its points 20 % off their pixels (another stream's camera_info).
TEST(CalibrateBadInput, CameraInfoThatDoesNotProjectTheCloud)
{
  TempDir dir;
  const std::string info = dir.file("other_stream.yaml");
  vsc::CameraIntrinsics other;
  other.fx *= 1.2;
  other.fy *= 1.2;
  writeFile(info, cameraInfoText(other));
  expectBadInput(calibrate(goodArgs({"--camera-info", info})),
                 {info, data("multi_0.pcd"), "own pixels", "fx 438.60", "fx 365.50"});
}

// The fixture's cloud in millimetres.
TEST(CalibrateBadInput, CloudInMillimetres)
{
  TempDir dir;
  pcl::PointCloud<pcl::PointXYZ> cloud;
  ASSERT_EQ(pcl::io::loadPCDFile(data("multi_0.pcd"), cloud), 0);
  for (auto& p : cloud)
    p.getVector3fMap() *= 1000.0f;
  ASSERT_EQ(pcl::io::savePCDFileBinary(dir.file("mm.pcd"), cloud), 0);
  expectBadInput(calibrateCloud(dir.file("mm.pcd")), {"frame 0", "millimetres"});
}

TEST(CalibrateBadInput, BadCameraInfoFiles)
{
  TempDir dir;
  const std::string info = dir.file("info.yaml");
  expectBadInput(calibrate(goodArgs({"--camera-info", info})), {info, "not found"});
  writeFile(info, "image_height: 424\n"
                  "camera_matrix: {rows: 3, cols: 3, data: [365.5, 0, 255.5, 0, 365.5, 207.5, 0, 0, 1]}\n");
  expectBadInput(calibrate(goodArgs({"--camera-info", info})), {info, "image_width"});
  writeFile(info, "image_width: 512\nimage_height: 424\ncamera_matrix: {rows: 3, cols: 3, data: [365.5, 0, 255.5]}\n");
  expectBadInput(calibrate(goodArgs({"--camera-info", info})), {info, "camera_matrix"});
  writeFile(info, "image_width: 512\nimage_height: 424\n"
                  "camera_matrix: {rows: 3, cols: 3, data: [0, 0, 0, 0, 0, 0, 0, 0, 0]}\n"
                  "projection_matrix: {rows: 3, cols: 4, data: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}\n");
  expectBadInput(calibrate(goodArgs({"--camera-info", info})), {info, "projection_matrix", "focal lengths"});
  expectBadInput(calibrate(goodArgs({"--camera-info"})), {"--camera-info"});
}

TEST(CalibrateBadInput, FramesOfDifferentSizes)
{
  TempDir dir;
  const std::string zed = writeZedCloud(dir);
  expectBadInput(calibrate({"--urdf", kUrdf, "--frame", data("multi_0.yaml"), data("multi_0.pcd"), "--frame",
                            data("multi_0.yaml"), zed, "--initial", multiGuess(), "--json"}),
                 {"960x540", "512x424", "zed_0.pcd", "multi_0.pcd"});
}

// ---- a cloud without the robot: not converged, never a confident wrong pose -----------------------------------

void expectNotConverged(const RunResult& r)
{
  ASSERT_FALSE(r.signaled) << r;
  EXPECT_EQ(r.code, 3) << r;
  Json j;
  ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
  Eigen::Isometry3d pose;
  ASSERT_TRUE(checkContract(j, pose)) << r;
  EXPECT_FALSE(j.get("converged")->b) << r;
  const Json* reason = j.get("reason");
  ASSERT_NE(reason, nullptr) << r;
  ASSERT_EQ(reason->type, Json::Type::String) << r;
  EXPECT_FALSE(reason->text.empty()) << r;
  EXPECT_TRUE(contains(r.err, "NOT converged")) << r;
}

TEST(CalibrateNoRobot, GuessAtTheTrueCamera)
{
  TempDir dir;
  const std::string yaml = dir.file("result.yaml");
  const RunResult r = calibrate({"--urdf", kUrdf, "--frame", data("norobot_0.yaml"), data("norobot_0.pcd"),
                                 "--initial", xyzRpyText(norobotTruth()), "--json", "--output", yaml});
  expectNotConverged(r);
  EXPECT_FALSE(fs::exists(yaml)) << "a result that did not converge is not written\n" << r;
}

TEST(CalibrateNoRobot, GuessWhereTheRobotWouldBeInView)
{
  // The joints and cloud of the norobot set with a guess that puts the robot in view: the real cloud has no
  // robot where the model says it should be.
  const RunResult r = calibrate({"--urdf", kUrdf, "--frame", data("norobot_0.yaml"), data("norobot_0.pcd"),
                                 "--initial", xyzRpyText(multiTruth()), "--json"});
  expectNotConverged(r);
}

// ---- simulate ---------------------------------------------------------------------------------------------------

TEST(Simulate, WritesAnOrganizedCloudThatCalibrateAccepts)
{
  TempDir dir;
  const RunResult sim =
      run(kSimulate, {"--urdf", kUrdf, "--out-dir", dir.path(), "--name", "rt", "--look-at",
                      "1.55 0.65 0.95  0.15 0.0 0.35", "--joints", "-0.9 -0.3 0.8 1.1 -0.6 0.9 -0.4", "--no-noise"});
  ASSERT_EQ(sim.code, 0) << sim;
  const std::string pcd = dir.file("rt_0.pcd"), joints = dir.file("rt_0.yaml"), truth = dir.file("rt_truth.yaml");
  ASSERT_TRUE(fs::is_regular_file(pcd)) << sim;
  ASSERT_TRUE(fs::is_regular_file(joints)) << sim;
  ASSERT_TRUE(fs::is_regular_file(truth)) << sim;

  auto header = pcdHeader(pcd);
  EXPECT_EQ(header["WIDTH"], "512");
  EXPECT_EQ(header["HEIGHT"], "424");
  EXPECT_EQ(header["POINTS"], "217088");
  EXPECT_EQ(header["DATA"], "binary");
  EXPECT_TRUE(contains(" " + header["FIELDS"] + " ", " x y z ")) << header["FIELDS"];
  EXPECT_GE(fs::file_size(pcd), 217088u * 12u);
  const std::string joint_text = readText(joints);
  EXPECT_TRUE(contains(joint_text, "header:")) << joint_text;
  EXPECT_TRUE(contains(joint_text, "---")) << joint_text;

  const Eigen::Isometry3d T_truth = readTruth(truth);
  EXPECT_LT(errorMm(T_truth, multiTruth()), 1e-3) << "the same look-at as the multi fixtures";
  const std::string guess = xyzRpyText(perturbed(T_truth, {-0.02, 0.03, -0.01}, 3.0, {1.0, 0.2, -0.4}));
  const RunResult cal =
      calibrate({"--urdf", kUrdf, "--frame", joints, pcd, "--initial", guess, "--json"});
  expectGoodRun(cal, 1, T_truth, 3.0, 0.2);
}

TEST(Simulate, RejectsAWrongNumberOfJointValues)
{
  TempDir dir;
  const RunResult r = run(kSimulate, {"--urdf", kUrdf, "--out-dir", dir.path(), "--name", "bad", "--camera",
                                      "1.5 0.6 0.9 -1.9 0 2.0", "--joints", "0.1 0.2 0.3", "--no-noise"});
  EXPECT_EQ(r.code, 2) << r;
  EXPECT_TRUE(contains(r.err, "--joints")) << r;
  EXPECT_FALSE(fs::exists(dir.file("bad_0.pcd"))) << r;
}

TEST(Simulate, RejectsBadArguments)
{
  TempDir dir;
  const RunResult unknown = run(kSimulate, {"--urdf", kUrdf, "--out-dir", dir.path(), "--name", "x", "--camera",
                                            "1 0 1 0 0 0", "--joints", "0 0 0 0 0 0 0", "--wobble"});
  EXPECT_EQ(unknown.code, 2) << unknown;
  EXPECT_TRUE(contains(unknown.err, "--wobble")) << unknown;
  const RunResult camera = run(kSimulate, {"--urdf", kUrdf, "--out-dir", dir.path(), "--name", "x", "--camera",
                                           "1 0 1 0", "--joints", "0 0 0 0 0 0 0"});
  EXPECT_EQ(camera.code, 2) << camera;
  EXPECT_TRUE(contains(camera.err, "--camera")) << camera;
  const RunResult urdf = run(kSimulate, {"--urdf", dir.file("nope.urdf"), "--out-dir", dir.path(), "--name", "x",
                                         "--camera", "1 0 1 0 0 0", "--joints", "0 0 0 0 0 0 0"});
  EXPECT_EQ(urdf.code, 2) << urdf;
  EXPECT_TRUE(contains(urdf.err, "nope.urdf")) << urdf;
}

TEST(RvizConfig, FollowsTheInstanceNamespace)
{
  // scripts/rviz_config.sh as the launch files run it: the command after -- gets -d of the written copy.
  TempDir dir;
  const std::string script = kSource + "/scripts/rviz_config.sh";
  const std::string rviz_template = kSource + "/config/calibration.rviz";
  const RunResult r = run("/usr/bin/env", {"ROS_HOME=" + dir.path(), "ROS_NAMESPACE=/cell", "/bin/bash", script,
                                           "--calibration", "left/calibration", "--points", "/kinect2_left/sd/points",
                                           "--fixed-frame", "world", "--", "/bin/echo", "-d", rviz_template, "--extra"});
  ASSERT_EQ(r.code, 0) << r;
  const std::string written = dir.file("virtual_sensor_calibration/rviz/cell_left_calibration.rviz");
  EXPECT_EQ(r.out, "-d " + written + " --extra\n") << r;
  const std::string config = readText(written);
  EXPECT_TRUE(contains(config, "Topic: /cell/left/calibration/virtual_cloud\n")) << config;
  EXPECT_TRUE(contains(config, "Topic: /cell/left/calibration/aligned_cloud\n")) << config;
  EXPECT_TRUE(contains(config, "Topic: /kinect2_left/sd/points\n")) << config;
  EXPECT_TRUE(contains(config, "Fixed Frame: world\n")) << config;
  EXPECT_FALSE(contains(config, "Topic: /calibration/")) << config;
  // Everything else is the template's.
  const std::string original = readText(rviz_template);
  EXPECT_EQ(std::count(config.begin(), config.end(), '\n'), std::count(original.begin(), original.end(), '\n'));

  const RunResult bad = run("/usr/bin/env", {"ROS_HOME=" + dir.path(), "/bin/bash", script, "--calibration", "a b",
                                             "--template", rviz_template});
  EXPECT_EQ(bad.code, 2) << bad;
  EXPECT_TRUE(contains(bad.err, "a b")) << bad;
}

// ---- bench --json and its charts -----------------------------------------------------------------------

TEST(Bench, JsonCarriesEveryTrialAndThePlotScriptDrawsIt)
{
  TempDir dir;
  const int trials = 3;
  const RunResult r = run(kBench, {"--trials", std::to_string(trials), "--suite", "ideal", "--levels", "small,medium",
                                   "--json"},
                          180.0);
  ASSERT_EQ(r.code, 0) << r;
  Json j;
  ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
  for (const char* key : {"machine", "date", "seed", "levels", "trials_per_level", "pipelines", "tracking_update_ms",
                          "peak_rss_mb"})
    EXPECT_TRUE(j.has(key)) << key << "\n" << r.out;
  ASSERT_TRUE(j.has("date"));
  const std::string date = j.get("date")->text;
  EXPECT_EQ(date.size(), 20u) << date;  // 2026-12-13T09:41:00Z
  EXPECT_EQ(date.back(), 'Z') << date;
  ASSERT_TRUE(j.has("levels") && j.get("levels")->has("medium")) << r.out;
  EXPECT_NEAR(j.get("levels")->get("medium")->get("distance_m")->number, 0.10, 1e-12);
  EXPECT_NEAR(j.get("levels")->get("medium")->get("angle_deg")->number, 10.0, 1e-9);
  for (const char* pipeline : {"paper", "default"})
    for (const char* level : {"small", "medium"})
    {
      const Json* L = j.get("pipelines")->get(pipeline)->get(level);
      ASSERT_NE(L, nullptr) << pipeline << " " << level;
      const Json* each = L->get("per_trial");
      ASSERT_NE(each, nullptr) << pipeline << " " << level << "\n" << r.out;
      for (const char* key : {"translation_mm", "rotation_deg", "total_ms"})
        ASSERT_EQ(each->get(key)->items.size(), static_cast<std::size_t>(trials)) << pipeline << " " << level << " " << key;
      // The per-trial errors are the ones the median summarises (3 trials: the middle one).
      for (const char* key : {"translation_mm", "rotation_deg"})
      {
        std::vector<double> v;
        for (const auto& x : each->get(key)->items)
          v.push_back(x.number);
        std::sort(v.begin(), v.end());
        EXPECT_NEAR(v[1], L->get(key)->get("median")->number, 1e-6 * (1.0 + v[1])) << pipeline << " " << level << " " << key;
      }
    }

  const std::string json_file = dir.file("bench.json");
  writeFile(json_file, r.out);
  const std::string charts = dir.file("charts");
  const RunResult plot = run("/usr/bin/python3", {kSource + "/scripts/plot_bench.py", json_file, "--out", charts}, 120.0);
  ASSERT_EQ(plot.code, 0) << plot;
  EXPECT_TRUE(contains(plot.out, "default")) << plot;  // the summary table
  for (const char* name : {"error_vs_offset.png", "time_per_stage.png", "success_rate.png"})
  {
    const std::string path = charts + "/" + name;
    ASSERT_TRUE(fs::is_regular_file(path)) << path << "\n" << plot;
    const std::string bytes = readText(path);
    EXPECT_EQ(bytes.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8)) << path;
    EXPECT_GT(bytes.size(), 10000u) << path << " is suspiciously small";
  }
}

// A dataset in the layout of ../shared/data/real (README there), from the package's simulator: three frames of the
// multi fixtures' camera, each point on its pixel's ray as a driver makes it from a depth image, and the robot mask.
// `unorganized` writes each cloud without its NaN pixels.
void writeRealLayout(const std::string& dir, bool unorganized)
{
  fs::create_directories(dir + "/robot");
  fs::copy_file(kUrdf, dir + "/robot/sia5.urdf");
  const vsc::CameraIntrinsics K;
  writeFile(dir + "/camera_info.yaml", cameraInfoText(K));
  const Eigen::Isometry3d T = multiTruth();
  const Eigen::Quaterniond q(T.linear());
  std::ostringstream ref;
  ref.precision(12);
  ref << "parent_frame: base_link\nchild_frame: camera_optical\nestimates:\n  hydra_robust:\n    translation: ["
      << T.translation().x() << ", " << T.translation().y() << ", " << T.translation().z() << "]\n    rotation_xyzw: ["
      << q.x() << ", " << q.y() << ", " << q.z() << ", " << q.w() << "]\n";
  writeFile(dir + "/reference_poses.yaml", ref.str());
  vsc::KinectSimulator sim(*vsc_test::sia5(), vsc::CellSettings(), vsc::KinectNoiseSettings(), K);
  for (int k = 0; k < 3; ++k)
  {
    const std::string frame = dir + "/frame_" + std::to_string(k);
    fs::create_directories(frame);
    const vsc::JointPositions joints = vsc::loadJointsYaml(data("multi_" + std::to_string(k) + ".yaml"));
    fs::copy_file(data("multi_" + std::to_string(k) + ".yaml"), frame + "/joints.yaml");
    const vsc::SimulatedFrame f = sim.render(joints, T, 40 + k);
    vsc_test::putPointsOnTheirRays(*f.cloud, K);
    cv::Mat mask(K.height, K.width, CV_8UC1);
    for (int i = 0; i < K.width * K.height; ++i)
      mask.data[i] = f.robot_mask[static_cast<std::size_t>(i)] ? 255 : 0;
    ASSERT_TRUE(cv::imwrite(frame + "/robot_mask.png", mask));
    pcl::PointCloud<pcl::PointXYZ> loose;
    for (const auto& p : *f.cloud)
      if (std::isfinite(p.z))
        loose.push_back(p);
    ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(frame + "/cloud.pcd", unorganized ? loose : *f.cloud), 0);
  }
}

// bench --real takes its clouds as calibrate does: an unorganized copy of a dataset scores as the dataset itself.
// (Before, the robot mask was read against the unorganized cloud's i-th point as if it were the i-th pixel.)
TEST(Bench, RealModeScoresAnUnorganizedCopyAsTheDataset)
{
  TempDir dir;
  std::map<bool, Json> figures;
  for (const bool unorganized : {false, true})
  {
    SCOPED_TRACE(unorganized ? "unorganized" : "organized");
    const std::string set = dir.file(unorganized ? "loose" : "organized");
    ASSERT_NO_FATAL_FAILURE(writeRealLayout(set, unorganized));
    const RunResult r = run(kBench, {"--real", set, "--levels", "small", "--json"}, 300.0);
    ASSERT_EQ(r.code, 0) << r;
    Json j;
    ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
    const Json* level = j.get("real") ? j.get("real")->get(unorganized ? "loose" : "organized") : nullptr;
    ASSERT_TRUE(level && level->has("small")) << r.out;
    figures[unorganized] = *level->get("small");
  }
  const Json &a = figures[false], &b = figures[true];
  // The simulated robot stands at the reference: the residual is the sensor's noise, about a millimetre.
  EXPECT_LT(a.get("residual_mm")->number, 3.0);
  EXPECT_LT(a.get("repeatability_mm")->get("median")->number, 1.0);
  for (const char* key : {"residual_mm", "split_half_mm", "single_residual_mm"})
    EXPECT_NEAR(b.get(key)->number, a.get(key)->number, 1e-6) << key;
  EXPECT_NEAR(b.get("repeatability_mm")->get("median")->number, a.get("repeatability_mm")->get("median")->number, 1e-6);
  EXPECT_EQ(b.get("accepted")->number, a.get("accepted")->number);
}

// bench --unorganized gives each simulated cloud unorganized, as calibrate takes one without camera_info. The realistic
// world's rays lie on its camera's pixel grid, so each trial must come out as with the organized cloud: the same image,
// with intrinsics that agree with the organized cloud's fit to about 1e-6 (a trial's result moves by 0.02 mm; by 0.11 mm
// with PCL 1.10 and its kd-tree, on Ubuntu 20.04).
TEST(Bench, UnorganizedRealisticCloudsComeOutAsTheImages)
{
  std::map<bool, Json> trials;
  for (const bool unorganized : {false, true})
  {
    std::vector<std::string> args = {"--trials", "2", "--suite", "realistic", "--levels", "small", "--json"};
    if (unorganized)
      args.push_back("--unorganized");
    const RunResult r = run(kBench, args, 300.0);
    ASSERT_EQ(r.code, 0) << r;
    Json j;
    ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
    EXPECT_EQ(j.has("unorganized_clouds"), unorganized) << r.out;
    const Json* each = j.get("realistic") ? j.get("realistic")->get("pipelines")->get("default")->get("small") : nullptr;
    ASSERT_TRUE(each && each->has("per_trial")) << r.out;
    trials[unorganized] = *each->get("per_trial");
  }
  const auto& a = trials[false].get("translation_mm")->items;
  const auto& b = trials[true].get("translation_mm")->items;
  ASSERT_EQ(a.size(), 2u);
  ASSERT_EQ(b.size(), a.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    EXPECT_NEAR(b[i].number, a[i].number, 0.25) << "trial " << i;
}

// A realistic trial written by --dump-realistic replays with calibrate: the same cloud, joints and guess give the
// error the bench scored; a directory that cannot be written is an error that names the file.
TEST(Bench, DumpedRealisticTrialReplaysWithCalibrate)
{
  TempDir dir;
  const RunResult r = run(kBench, {"--trials", "1", "--suite", "realistic", "--levels", "small", "--json",
                                   "--dump-realistic", dir.path()},
                          300.0);
  ASSERT_EQ(r.code, 0) << r;
  Json j;
  ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
  const Json* small = j.get("realistic") ? j.get("realistic")->get("pipelines")->get("default")->get("small") : nullptr;
  ASSERT_TRUE(small && small->has("per_trial")) << r.out;
  const auto& scored = small->get("per_trial")->get("translation_mm")->items;
  ASSERT_EQ(scored.size(), 1u);

  const std::string truth = dir.file("trial_0_truth.yaml");
  const Eigen::Isometry3d T_true = readTruth(truth);
  std::string guess;
  for (std::istringstream in(readText(truth)); std::getline(in, guess);)
    if (guess.rfind("guess_small:", 0) == 0)
      break;
  ASSERT_EQ(guess.rfind("guess_small:", 0), 0u) << readText(truth);
  guess = guess.substr(guess.find('"') + 1);
  guess = guess.substr(0, guess.find('"'));
  const RunResult c = calibrate({"--urdf", kUrdf, "--frame", dir.file("trial_0.yaml"), dir.file("trial_0.pcd"),
                                 "--initial", guess, "--json"});
  ASSERT_TRUE(c.code == 0 || c.code == 3) << c;
  Json result;
  ASSERT_TRUE(parseJsonObject(c.out, result)) << c;
  Eigen::Isometry3d T;
  ASSERT_TRUE(checkContract(result, T)) << c.out;
  EXPECT_NEAR((T.translation() - T_true.translation()).norm() * 1e3, scored[0].number, 0.05) << c.out;

  const RunResult bad = run(kBench, {"--trials", "1", "--suite", "realistic", "--levels", "small", "--dump-realistic",
                                     dir.file("no/such/dir")},
                            300.0);
  EXPECT_EQ(bad.code, 2) << bad;
  EXPECT_TRUE(contains(bad.err, "trial_0.pcd")) << bad;
}

// The mismatch trials give DESIGN.md's `mismatch` object, each estimate scored once per group.
TEST(Bench, MismatchTrialsGiveTheDesignKeys)
{
  const RunResult r = run(kBench, {"--suite", "mismatch", "--groups", "1", "--json"}, 300.0);
  ASSERT_EQ(r.code, 0) << r;
  Json j;
  ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
  const Json* m = j.get("mismatch");
  ASSERT_NE(m, nullptr) << r.out;
  EXPECT_EQ(m->get("frames")->number, 5.0);
  for (const char* level : {"off", "on", "moving"})
  {
    ASSERT_TRUE(m->has(level)) << level;
    EXPECT_EQ(m->get(level)->get("trials")->number, 1.0) << level;
    EXPECT_TRUE(m->get(level)->get("translation_mm")->has("median")) << level;
  }
  for (const char* key : {"depth_offset_error_mm", "depth_scale_error", "joint_offset_error_deg", "time_offset_error_ms"})
  {
    ASSERT_TRUE(m->has(key) && m->get(key)->has("median")) << key << "\n" << r.out;
    EXPECT_GE(m->get(key)->get("median")->number, 0.0) << key;
  }
  // One group: the depth offset, the scale and the time offset are scored once each, whether held or estimated.
  for (const char* key : {"depth_offset_error_mm", "depth_scale_error", "time_offset_error_ms"})
    EXPECT_EQ(m->get(key)->get("n")->number, 1.0) << key;
  ASSERT_TRUE(m->has("nothing_wrong"));
  EXPECT_TRUE(m->get("nothing_wrong")->has("camera_error_on_over_off"));
  const RunResult bad = run(kBench, {"--suite", "mismatch", "--groups", "0", "--mismatch-estimate", "depth_offset,gain"});
  EXPECT_EQ(bad.code, 2) << bad;
  EXPECT_TRUE(contains(bad.err, "'gain'")) << bad;
}

// Where only the mismatch is wrong (a depth offset and scale, encoder offsets), the estimation recovers the depth
// scale and brings the camera in. The depth scale's regressor was the measured depth, which carries the noise that is
// in the residual too: that biased the scale, and these three groups came out at 0.13 % and 1.73 mm.
TEST(Bench, MismatchTrialsRecoverTheDepthScaleWhereOnlyTheMismatchIsWrong)
{
  const RunResult r =
      run(kBench, {"--suite", "mismatch", "--groups", "3", "--json", "--realistic-off",
                   "detail,cable,tool,second_robot,base_clutter,flying,multipath,intrinsics"}, 300.0);
  ASSERT_EQ(r.code, 0) << r;
  Json j;
  ASSERT_TRUE(parseJsonObject(r.out, j)) << r;
  const Json* m = j.get("mismatch");
  ASSERT_TRUE(m && m->has("depth_scale_error") && m->has("on")) << r.out;
  EXPECT_LT(m->get("depth_scale_error")->get("median")->number, 0.0006) << r.out;
  EXPECT_LT(m->get("on")->get("translation_mm")->get("median")->number, 1.5) << r.out;
  EXPECT_GT(m->get("off")->get("translation_mm")->get("median")->number, 3.0) << "the mismatch must matter";
}

TEST(Bench, PlotScriptRejectsInputWithoutSuites)
{
  TempDir dir;
  writeFile(dir.file("real.json"), "{\"machine\": \"m\", \"real\": {}}");
  const RunResult r = run("/usr/bin/python3", {kSource + "/scripts/plot_bench.py", dir.file("real.json"), "--out",
                                               dir.file("charts")});
  EXPECT_EQ(r.code, 2) << r;
  writeFile(dir.file("broken.json"), "{\"machine\": ");
  const RunResult b = run("/usr/bin/python3", {kSource + "/scripts/plot_bench.py", dir.file("broken.json")});
  EXPECT_EQ(b.code, 2) << b;
}

TEST(Scripts, ReplicateVisualsMultipliesTheTrianglesOfMeshVisualsOnly)
{
  TempDir src, out;
  writeFile(src.file("tet.stl"), vsc_test::binaryStl(vsc_test::tetrahedron(0.1f)));
  writeFile(src.file("robot.urdf"), R"(<robot name="r">
  <link name="base"><visual><geometry><mesh filename="tet.stl"/></geometry></visual>
    <visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
  <link name="arm"><visual><origin xyz="0 0 0.2"/><geometry><mesh filename="tet.stl"/></geometry></visual></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>)");
  const std::string script = kSource + "/scripts/replicate_visuals.py";
  const RunResult r = run("/usr/bin/python3", {script, src.file("robot.urdf"), "3", out.file("robot_x3.urdf")});
  ASSERT_EQ(r.code, 0) << r;
  auto triangles = [](const std::string& urdf) {
    std::size_t n = 0;
    const auto model = vsc::RobotModel::fromUrdfFile(urdf);  // alive through the loop, which reads into it
    for (const auto& g : model->geometry())
      n += g.mesh.triangles.size();
    return n;
  };
  const std::size_t box = 12, tet = 4;
  ASSERT_EQ(triangles(src.file("robot.urdf")), 2 * tet + box);
  EXPECT_EQ(triangles(out.file("robot_x3.urdf")), 3 * 2 * tet + box) << "the mesh visuals three times, the box once";
  const RunResult bad = run("/usr/bin/python3", {script, src.file("robot.urdf"), "none", out.file("bad.urdf")});
  EXPECT_EQ(bad.code, 2) << bad;
  EXPECT_TRUE(contains(bad.err, "'none'")) << bad;
}

TEST(Bench, PlotOptionIsGone)
{
  const RunResult r = run(kBench, {"--plot", "/tmp"});
  EXPECT_EQ(r.code, 2) << r;
  EXPECT_TRUE(contains(r.err, "plot_bench.py")) << "the usage names the chart script\n" << r;
}

}  // namespace

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  if (access(kCalibrate.c_str(), X_OK) != 0 || access(kSimulate.c_str(), X_OK) != 0)
  {
    std::fprintf(stderr, "test_tools: the tools are not built: %s, %s\n", kCalibrate.c_str(), kSimulate.c_str());
    return 1;
  }
  return RUN_ALL_TESTS();
}
