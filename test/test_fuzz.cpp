// Mutation fuzzing of the offline tool: `calibrate` is run on valid inputs of which one at a time (the PCD
// cloud, the URDF, a mesh it names, the joints YAML, the parameters YAML, the camera_info YAML) is corrupted,
// with fixed seeds (half the corrupt clouds with `--report` too). Whatever the corruption, the tool must end with
// one of its documented exit codes (0 converged, 2 bad input, 3 not converged), never with a signal, an abort or a
// hang, and a bad input must be named on stderr.
#include "fixtures.h"
#include "run_tool.h"
#include "test_util.h"

#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#ifndef VSC_SOURCE_DIR
#error "VSC_SOURCE_DIR must be defined (the package source directory)"
#endif
#ifndef VSC_TOOL_DIR
#error "VSC_TOOL_DIR must be defined (the directory of the built tools)"
#endif

namespace
{
const std::string kSource = VSC_SOURCE_DIR;
const std::string kData = kSource + "/test/data";
const std::string kCalibrate = std::string(VSC_TOOL_DIR) + "/calibrate";
// Near the fixture's true camera (the usual case), and 25 cm / 25 deg off (the start hypotheses run).
const char* const kNearGuess = "1.57 0.63 0.96 -1.9 0 2.0";
const char* const kFarGuess = "1.8 0.9 1.2 -1.5 0.3 2.4";
constexpr int kCasesPerInput = 40;

std::string readFile(const std::string& path)
{
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Deterministic choices from one seed (std::mt19937 is the same everywhere; the distributions are not).
class Dice
{
public:
  explicit Dice(std::uint32_t seed) : rng_(seed) {}
  std::size_t below(std::size_t n) { return n ? rng_() % n : 0; }
  bool chance(unsigned percent) { return rng_() % 100 < percent; }

private:
  std::mt19937 rng_;
};

const std::vector<std::string> kBadNumbers = {"nan", "inf", "-inf", "1e308", "-1e39", "1e5", "-0", "0", "9999",
                                              "1e-320", "abc", "", "0x7f", "[", "]", ":"};

// One textual corruption: a byte changed, a number replaced by a special value, a line dropped or repeated,
// the file cut short, or garbage inserted.
std::string mutateText(std::string text, Dice& dice)
{
  if (text.empty())
    return "x";
  switch (dice.below(6))
  {
    case 0:
      for (std::size_t k = 1 + dice.below(4); k > 0; --k)
        text[dice.below(text.size())] = static_cast<char>(dice.below(256));
      break;
    case 1:
    {
      std::vector<std::size_t> starts;  // where numbers begin
      for (std::size_t i = 0; i < text.size(); ++i)
        if ((std::isdigit(static_cast<unsigned char>(text[i])) || text[i] == '-') &&
            (i == 0 || !std::isalnum(static_cast<unsigned char>(text[i - 1]))))
          starts.push_back(i);
      if (starts.empty())
        break;
      for (std::size_t k = 1 + dice.below(3); k > 0; --k)
      {
        const std::size_t i = starts[dice.below(starts.size())];
        std::size_t j = i + 1;
        while (j < text.size() && (std::isalnum(static_cast<unsigned char>(text[j])) || text[j] == '.' ||
                                   text[j] == '-' || text[j] == '+'))
          ++j;
        if (i < text.size())
          text.replace(i, j - i, kBadNumbers[dice.below(kBadNumbers.size())]);
      }
      break;
    }
    case 2:
    case 3:
    {
      std::vector<std::string> lines;
      std::stringstream in(text);
      for (std::string line; std::getline(in, line);)
        lines.push_back(line);
      const std::size_t at = dice.below(lines.size());
      if (dice.below(2) == 0 || lines.size() < 2)
        lines.insert(lines.begin() + static_cast<long>(at), lines[at]);
      else
        lines.erase(lines.begin() + static_cast<long>(at));
      text.clear();
      for (const auto& l : lines)
        text += l + "\n";
      break;
    }
    case 4:
      text.resize(dice.below(text.size()));
      break;
    default:
    {
      std::string garbage;
      for (std::size_t k = 1 + dice.below(16); k > 0; --k)
        garbage += static_cast<char>(dice.below(256));
      text.insert(dice.below(text.size()), garbage);
      break;
    }
  }
  return text;
}

// Bytes changed in the binary part of a file (after `skip` header bytes), or the file cut short.
std::string mutateBinary(std::string data, std::size_t skip, Dice& dice)
{
  if (data.size() <= skip)
    return data;
  if (dice.chance(20))
  {
    data.resize(skip + dice.below(data.size() - skip));
    return data;
  }
  for (std::size_t k = 1 + dice.below(64); k > 0; --k)
    data[skip + dice.below(data.size() - skip)] = static_cast<char>(dice.below(256));
  return data;
}

// The cloud with some points' coordinates set to values a broken driver may send.
pcl::PointCloud<pcl::PointXYZ> mutatePoints(pcl::PointCloud<pcl::PointXYZ> cloud, Dice& dice)
{
  const float inf = std::numeric_limits<float>::infinity(), nan = std::numeric_limits<float>::quiet_NaN();
  const float values[] = {inf, -inf, nan, 1e5f, -2e4f, 1e30f, -3e38f, 9999.0f, 0.0f, -0.0f, 1e-40f, 50.0f};
  const std::size_t count = dice.chance(10) ? cloud.size() : 1 + dice.below(dice.chance(50) ? 50 : 20000);
  for (std::size_t k = 0; k < count; ++k)
  {
    auto& p = cloud[dice.below(cloud.size())];
    const float v = values[dice.below(sizeof(values) / sizeof(values[0]))];
    switch (dice.below(4))
    {
      case 0:
        p.x = v;
        break;
      case 1:
        p.y = v;
        break;
      case 2:
        p.z = v;
        break;
      default:
        p.x = p.y = p.z = v;
    }
  }
  if (dice.chance(20))
    cloud.is_dense = true;  // a header that claims no NaN
  return cloud;
}

// What a case corrupts.
enum class Input
{
  Cloud,
  Urdf,
  Mesh,
  Joints,
  Params,
  CameraInfo
};

const char* inputName(Input input)
{
  switch (input)
  {
    case Input::Cloud:
      return "cloud";
    case Input::Urdf:
      return "urdf";
    case Input::Mesh:
      return "mesh";
    case Input::Joints:
      return "joints";
    case Input::Params:
      return "params";
    case Input::CameraInfo:
      return "camera_info";
  }
  return "?";
}

// The valid inputs, written once into a directory; each case writes its corrupted copy beside them.
class FuzzInputs
{
public:
  FuzzInputs()
  {
    dir_ = tmp_.path();
    pcl::io::loadPCDFile(kData + "/multi_0.pcd", cloud_);
    pcl::io::savePCDFileBinary(dir_ + "/cloud.pcd", cloud_);
    cloud_binary_ = readFile(dir_ + "/cloud.pcd");
    pcl::io::savePCDFileASCII(dir_ + "/cloud_ascii.pcd", cloud_);
    cloud_ascii_ = readFile(dir_ + "/cloud_ascii.pcd");
    mesh_ = vsc_test::binaryStl(vsc_test::tetrahedron(0.3f));
    urdf_ = readFile(kSource + "/urdf/sia5.urdf");
    const std::string tool =
        "  <link name=\"fuzz_tool\"><visual><geometry><mesh filename=\"file://CASEDIR/MESH\"/></geometry></visual>"
        "</link>\n"
        "  <joint name=\"fuzz_tool_joint\" type=\"fixed\"><parent link=\"tool0\"/><child link=\"fuzz_tool\"/>"
        "<origin xyz=\"0 0 0.01\" rpy=\"0 0 0\"/></joint>\n";
    urdf_.insert(urdf_.rfind("</robot>"), tool);
    joints_ = readFile(kData + "/multi_0.yaml");
    params_ =
        "voxel_leaf_m: 0.01\nmax_range_m: 4.5\ncrop_margin_m: 0.1\nprojective_refinement: true\n"
        "correspondence_schedule_m: [0.15, 0.06, 0.025, 0.012]\n";
    camera_info_ =
        "image_width: 512\nimage_height: 424\ncamera_name: kinect2_ir\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [365.5, 0, 255.5, 0, 365.5, 207.5, 0, 0, 1]\ndistortion_model: plumb_bob\n"
        "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n"
        "rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"
        "projection_matrix:\n  rows: 3\n  cols: 4\n  data: [365.5, 0, 255.5, 0, 0, 365.5, 207.5, 0, 0, 0, 1, 0]\n";
  }

  // Writes the inputs of one case (one of them corrupted) and returns calibrate's arguments.
  std::vector<std::string> writeCase(Input input, std::uint32_t seed, bool corrupt = true)
  {
    Dice dice(seed);
    const std::string stem = dir_ + "/case";
    std::string cloud_path = dir_ + "/cloud.pcd";
    std::string urdf = urdf_, mesh = mesh_, joints = joints_, params = params_, camera_info = camera_info_;
    switch (corrupt ? input : Input::CameraInfo)
    {
      case Input::Cloud:
        cloud_path = stem + ".pcd";
        switch (dice.below(4))
        {
          case 0:
            pcl::io::savePCDFileBinary(cloud_path, mutatePoints(cloud_, dice));
            break;
          case 1:
            vsc_test::writeFile(cloud_path, mutateBinary(cloud_binary_, cloud_binary_.find("DATA binary") + 12, dice));
            break;
          case 2:  // the header of the binary file
          {
            const std::size_t data = cloud_binary_.find("DATA binary") + 12;
            vsc_test::writeFile(cloud_path, mutateText(cloud_binary_.substr(0, data), dice) + cloud_binary_.substr(data));
            break;
          }
          default:  // an ascii file: header and values alike
            vsc_test::writeFile(cloud_path, mutateText(cloud_ascii_, dice));
        }
        break;
      case Input::Urdf:
        urdf = mutateText(urdf, dice);
        break;
      case Input::Mesh:
        mesh = dice.chance(70) ? mutateBinary(mesh, 80, dice) : mutateText(mesh, dice);
        break;
      case Input::Joints:
        joints = mutateText(joints, dice);
        break;
      case Input::Params:
        params = mutateText(params, dice);
        break;
      case Input::CameraInfo:
        if (corrupt)
          camera_info = mutateText(camera_info, dice);
        break;
    }
    // The case's directory and mesh are named after the corruption, so that a case is the same in every run (the
    // directory's name is random, and its characters would change what the corruption picks).
    std::string named_urdf = urdf;
    for (std::size_t at = named_urdf.find("CASEDIR"); at != std::string::npos; at = named_urdf.find("CASEDIR", at + 1))
      named_urdf.replace(at, 7, dir_);
    for (std::size_t at = named_urdf.find("MESH"); at != std::string::npos; at = named_urdf.find("MESH", at + 1))
      named_urdf.replace(at, 4, "case.stl");
    vsc_test::writeFile(stem + ".urdf", named_urdf);
    vsc_test::writeFile(stem + ".stl", mesh);
    vsc_test::writeFile(stem + "_joints.yaml", joints);
    vsc_test::writeFile(stem + "_params.yaml", params);
    vsc_test::writeFile(stem + "_camera_info.yaml", camera_info);
    std::vector<std::string> args = {"--urdf",   stem + ".urdf", "--frame", stem + "_joints.yaml", cloud_path,
                                     "--params", stem + "_params.yaml", "--initial",
                                     corrupt && dice.chance(input == Input::Cloud ? 50 : 20) ? kFarGuess : kNearGuess};
    if (input == Input::CameraInfo || dice.chance(input == Input::Cloud ? 50 : 20))
    {
      args.push_back("--camera-info");
      args.push_back(stem + "_camera_info.yaml");
    }
    // Half the corrupt clouds also go through the residual images, which search the cloud once more.
    if (corrupt && input == Input::Cloud && dice.chance(50))
    {
      args.push_back("--report");
      args.push_back(stem + "_report");
    }
    return args;
  }

private:
  vsc_test::TempDir tmp_;
  std::string dir_;
  pcl::PointCloud<pcl::PointXYZ> cloud_;
  std::string cloud_binary_, cloud_ascii_, mesh_, urdf_, joints_, params_, camera_info_;
};

class CalibrateFuzz : public ::testing::TestWithParam<Input>
{
};

TEST_P(CalibrateFuzz, EveryCorruptionEndsWithADocumentedExitCode)
{
  FuzzInputs inputs;
  int counts[4] = {0, 0, 0, 0};  // exit 0, 2, 3, other
  for (int k = 0; k < kCasesPerInput; ++k)
  {
    const std::uint32_t seed = 1000u * (static_cast<std::uint32_t>(GetParam()) + 1u) + static_cast<std::uint32_t>(k);
    const std::vector<std::string> args = inputs.writeCase(GetParam(), seed);
    const vsc_test::RunResult r = vsc_test::run(kCalibrate, args, 60.0);
    const bool documented = !r.signaled && !r.timed_out && (r.code == 0 || r.code == 2 || r.code == 3);
    EXPECT_TRUE(documented) << inputName(GetParam()) << " case " << k << " (seed " << seed << ")\n" << r;
    if (r.code == 2)
    {
      EXPECT_NE(r.err.find("calibrate: "), std::string::npos) << "an input error without a message\n" << r;
    }
    ++counts[r.code == 0 ? 0 : r.code == 2 ? 1 : r.code == 3 ? 2 : 3];
  }
  std::cout << "[fuzz] " << inputName(GetParam()) << ": " << kCasesPerInput << " cases, exit 0: " << counts[0]
            << ", exit 2: " << counts[1] << ", exit 3: " << counts[2] << ", other: " << counts[3] << "\n";
}

INSTANTIATE_TEST_SUITE_P(Inputs, CalibrateFuzz,
                         ::testing::Values(Input::Cloud, Input::Urdf, Input::Mesh, Input::Joints, Input::Params,
                                           Input::CameraInfo),
                         [](const ::testing::TestParamInfo<Input>& info) { return std::string(inputName(info.param)); });

// The unmodified inputs calibrate, so that the cases above corrupt a run that works.
TEST(CalibrateFuzzInputs, UnmodifiedInputsConverge)
{
  FuzzInputs inputs;
  const vsc_test::RunResult r = vsc_test::run(kCalibrate, inputs.writeCase(Input::CameraInfo, 0, false), 60.0);
  EXPECT_EQ(r.code, 0) << r;
}
}  // namespace

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
