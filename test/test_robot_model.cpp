// RobotModel: URDF parsing, link geometry, mesh URI resolution, forward kinematics and bad input.
// Expected poses are worked out by hand from the URDF numbers.
#include "test_util.h"

#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <gtest/gtest.h>

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <set>
#include <tuple>

using namespace virtual_sensor_calibration;
using vsc_test::TempDir;
using vsc_test::writeFile;

namespace
{
constexpr double kTol = 1e-9;

const std::string kSia5Path = std::string(VSC_SOURCE_DIR) + "/urdf/sia5.urdf";

Eigen::Matrix3d Rx(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).toRotationMatrix(); }
Eigen::Matrix3d Ry(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix(); }
Eigen::Matrix3d Rz(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix(); }

const Eigen::Isometry3d& linkPose(const RobotModel& model, const PosedRobot& posed, const std::string& link)
{
  const int i = model.linkIndex(link);
  if (i < 0)
    throw std::runtime_error("no link " + link);
  return posed.T_base_link.at(static_cast<std::size_t>(i));
}

::testing::AssertionResult positionNear(const Eigen::Vector3d& actual, const Eigen::Vector3d& expected, double tol)
{
  if ((actual - expected).cwiseAbs().maxCoeff() <= tol)
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "position " << actual.transpose() << " != expected " << expected.transpose()
                                       << " (tol " << tol << ")";
}

::testing::AssertionResult rotationNear(const Eigen::Matrix3d& actual, const Eigen::Matrix3d& expected, double tol)
{
  if ((actual - expected).cwiseAbs().maxCoeff() <= tol)
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "rotation\n" << actual << "\n!= expected\n" << expected;
}

#define EXPECT_LINK_AT(model, posed, link, xyz, tol) \
  EXPECT_TRUE(positionNear(linkPose(model, posed, link).translation(), Eigen::Vector3d xyz, tol)) << "link " << link

const LinkGeometry* geometryOf(const RobotModel& model, const std::string& link)
{
  for (const auto& g : model.geometry())
    if (g.link == link)
      return &g;
  return nullptr;
}

void expectBox(const Eigen::AlignedBox3f& box, const Eigen::Vector3d& min, const Eigen::Vector3d& max, double tol)
{
  ASSERT_FALSE(box.isEmpty());
  for (int k = 0; k < 3; ++k)
  {
    EXPECT_NEAR(box.min()[k], min[k], tol) << "min, axis " << k;
    EXPECT_NEAR(box.max()[k], max[k], tol) << "max, axis " << k;
  }
}

void expectBox(const Eigen::AlignedBox3d& box, const Eigen::Vector3d& min, const Eigen::Vector3d& max, double tol)
{
  expectBox(Eigen::AlignedBox3f(box.cast<float>()), min, max, tol);
}

JointPositions sia5Zero()
{
  return {{"joint_s", 0.0}, {"joint_l", 0.0}, {"joint_e", 0.0}, {"joint_u", 0.0},
          {"joint_r", 0.0}, {"joint_b", 0.0}, {"joint_t", 0.0}};
}

std::string robot(const std::string& body, const std::string& name = "test_robot")
{
  return "<?xml version=\"1.0\"?>\n<robot name=\"" + name + "\">\n" + body + "\n</robot>\n";
}

std::string urdfLink(const std::string& name, const std::string& inner = "")
{
  return "<link name=\"" + name + "\">" + inner + "</link>\n";
}

std::string urdfJoint(const std::string& name, const std::string& type, const std::string& parent,
                      const std::string& child, const std::string& extra = "")
{
  return "<joint name=\"" + name + "\" type=\"" + type + "\"><parent link=\"" + parent + "\"/><child link=\"" + child +
         "\"/>" + extra + "</joint>\n";
}

std::string meshVisual(const std::string& uri, const std::string& scale = "")
{
  return "<visual><geometry><mesh filename=\"" + uri + "\"" + (scale.empty() ? "" : " scale=\"" + scale + "\"") +
         "/></geometry></visual>";
}

// A tree: base -> arm1 (revolute j1) -> arm2 (continuous j2) -> finger_l (prismatic slide),
// arm2 -> finger_r (prismatic slide_mimic, mimics slide), base -> sensor (fixed).
const std::string kTreeUrdf = robot(
    urdfLink("base") + urdfLink("arm1") + urdfLink("arm2") + urdfLink("finger_l") + urdfLink("finger_r") +
        urdfLink("sensor") +
    urdfJoint("j1", "revolute", "base", "arm1",
          R"(<origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/>)") +
    urdfJoint("j2", "continuous", "arm1", "arm2", R"(<origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>)") +
    urdfJoint("slide", "prismatic", "arm2", "finger_l",
          R"(<origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="0.05" effort="1" velocity="1"/>)") +
    urdfJoint("slide_mimic", "prismatic", "arm2", "finger_r",
          R"(<origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="-0.05" upper="0" effort="1" velocity="1"/>)"
          R"(<mimic joint="slide" multiplier="-1"/>)") +
    urdfJoint("sensor_mount", "fixed", "base", "sensor", R"(<origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/>)"),
    "tree_robot");

// A planar 2R arm in the xy plane: base -> l1 (j1 about z at height 0.5) -> l2 (j2 about z, 0.4 along x)
// -> tip (fixed, 0.3 along x).
const std::string kPlanarUrdf =
    robot(urdfLink("base") + urdfLink("l1") + urdfLink("l2") + urdfLink("tip") +
          urdfJoint("j1", "revolute", "base", "l1",
                R"(<origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>)") +
          urdfJoint("j2", "revolute", "l1", "l2",
                R"(<origin xyz="0.4 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>)") +
          urdfJoint("tip_joint", "fixed", "l2", "tip", R"(<origin xyz="0.3 0 0"/>)"));

// Saves and restores ROS_PACKAGE_PATH around a test.
class ScopedRosPackagePath
{
public:
  explicit ScopedRosPackagePath(const std::string& value)
  {
    const char* old = std::getenv("ROS_PACKAGE_PATH");
    had_ = old != nullptr;
    if (had_)
      old_ = old;
    setenv("ROS_PACKAGE_PATH", value.c_str(), 1);
  }
  ~ScopedRosPackagePath()
  {
    if (had_)
      setenv("ROS_PACKAGE_PATH", old_.c_str(), 1);
    else
      unsetenv("ROS_PACKAGE_PATH");
  }
  ScopedRosPackagePath(const ScopedRosPackagePath&) = delete;
  ScopedRosPackagePath& operator=(const ScopedRosPackagePath&) = delete;

private:
  bool had_ = false;
  std::string old_;
};

std::string tetStl(float scale = 1.0f) { return vsc_test::binaryStl(vsc_test::tetrahedron(scale)); }

// The link "part" of a one-link robot whose single visual is `visual`.
std::string oneMeshRobot(const std::string& uri, const std::string& scale = "")
{
  return robot(urdfLink("root") + urdfLink("part", meshVisual(uri, scale)) +
               urdfJoint("mount", "fixed", "root", "part", R"(<origin xyz="0 0 1"/>)"));
}

// The fixture tetrahedron (legs 0.1, 0.2, 0.3 times `scale`) must be the geometry of link "part".
void expectTetOnPart(const RobotModel& model, double scale = 1.0)
{
  const LinkGeometry* g = geometryOf(model, "part");
  ASSERT_NE(g, nullptr) << "link 'part' has no geometry";
  expectBox(g->mesh.bounds(), Eigen::Vector3d::Zero(),
            scale * Eigen::Vector3d(vsc_test::kTetA, vsc_test::kTetB, vsc_test::kTetC), 1e-6);
}

}  // namespace

// ---- URDF parsing -----------------------------------------------------------------------------------------

TEST(UrdfParsing, LinksJointsAndRoot)
{
  const auto model = RobotModel::fromUrdfString(kTreeUrdf);
  EXPECT_EQ(model->name(), "tree_robot");
  EXPECT_EQ(model->rootLink(), "base");
  EXPECT_EQ(model->baseFrame(), "base");
  EXPECT_EQ(model->linkNames().size(), 6u);
  EXPECT_EQ(model->linkNames().front(), "base");
  const std::set<std::string> links(model->linkNames().begin(), model->linkNames().end());
  EXPECT_EQ(links, (std::set<std::string>{"base", "arm1", "arm2", "finger_l", "finger_r", "sensor"}));
  for (const auto& l : links)
    EXPECT_EQ(model->linkNames().at(static_cast<std::size_t>(model->linkIndex(l))), l);
  EXPECT_EQ(model->linkIndex("base"), 0);
  EXPECT_EQ(model->linkIndex("no_such_link"), -1);

  const auto joints = model->jointNames();
  EXPECT_EQ(std::set<std::string>(joints.begin(), joints.end()),
            (std::set<std::string>{"j1", "j2", "slide", "slide_mimic", "sensor_mount"}));
  EXPECT_TRUE(model->hasJoint("sensor_mount"));
  EXPECT_TRUE(model->hasJoint("slide_mimic"));
  EXPECT_FALSE(model->hasJoint("j3"));

  // Movable, non-mimic joints only: not the fixed mount, not the mimic finger.
  const auto& active = model->activeJointNames();
  EXPECT_EQ(std::set<std::string>(active.begin(), active.end()), (std::set<std::string>{"j1", "j2", "slide"}));
  EXPECT_EQ(active.size(), 3u);
  // Parents come before children.
  EXPECT_LT(std::find(active.begin(), active.end(), "j1"), std::find(active.begin(), active.end(), "j2"));
  EXPECT_LT(std::find(active.begin(), active.end(), "j2"), std::find(active.begin(), active.end(), "slide"));

  EXPECT_TRUE(model->geometry().empty());  // no link has a visual
  EXPECT_EQ(model->triangleCount(), 0u);
}

TEST(UrdfParsing, ChainKeepsJointOrder)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  EXPECT_EQ(model->name(), "motoman_sia5");
  EXPECT_EQ(model->rootLink(), "base_link");
  EXPECT_EQ(model->baseFrame(), "base_link");
  EXPECT_EQ(model->activeJointNames(),
            (std::vector<std::string>{"joint_s", "joint_l", "joint_e", "joint_u", "joint_r", "joint_b", "joint_t"}));
  EXPECT_EQ(model->linkNames(), (std::vector<std::string>{"base_link", "link_s", "link_l", "link_e", "link_u", "link_r",
                                                          "link_b", "link_t", "tool0"}));
  EXPECT_TRUE(model->hasJoint("joint_t-tool0"));
  // Every link but tool0 has a visual.
  EXPECT_EQ(model->geometry().size(), 8u);
  EXPECT_EQ(geometryOf(*model, "tool0"), nullptr);
  EXPECT_GT(model->triangleCount(), 0u);
}

TEST(UrdfParsing, BaseFrameOption)
{
  RobotModelOptions options;
  options.base_frame = "arm1";
  const auto model = RobotModel::fromUrdfString(kTreeUrdf, options);
  EXPECT_EQ(model->baseFrame(), "arm1");
  EXPECT_EQ(model->rootLink(), "base");

  options.base_frame = "not_a_link";
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(kTreeUrdf, options), "not_a_link");
}

TEST(UrdfParsing, FloatingAndPlanarJointsAreFixedWithAWarning)
{
  const std::string urdf = robot(urdfLink("world") + urdfLink("body") + urdfLink("table") +
                                 urdfJoint("free", "floating", "world", "body", R"(<origin xyz="1 2 3"/>)") +
                                 urdfJoint("slide_plane", "planar", "world", "table", R"(<origin xyz="0 0 0.7"/>)"));
  vsc_test::LogCapture log;
  const auto model = RobotModel::fromUrdfString(urdf);
  EXPECT_EQ(log.countContaining("'free'"), 1u);
  EXPECT_EQ(log.countContaining("'slide_plane'"), 1u);
  EXPECT_TRUE(model->activeJointNames().empty());
  const PosedRobot posed = model->forwardKinematics({});
  EXPECT_LINK_AT(*model, posed, "body", (1, 2, 3), kTol);
  EXPECT_LINK_AT(*model, posed, "table", (0, 0, 0.7), kTol);
}

// ---- Forward kinematics -----------------------------------------------------------------------------------

TEST(ForwardKinematics, Sia5ZeroPose)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  const PosedRobot posed = model->forwardKinematics(sia5Zero());
  ASSERT_EQ(posed.T_base_link.size(), model->linkNames().size());
  // Joint origins along the chain: s at 0.31, e 0.27 higher, u 0.085 forward, r (0.27, 0, 0.06) on, t 0.134
  // along, tool0 0.011 beyond.
  EXPECT_LINK_AT(*model, posed, "base_link", (0, 0, 0), kTol);
  EXPECT_LINK_AT(*model, posed, "link_s", (0, 0, 0.31), kTol);
  EXPECT_LINK_AT(*model, posed, "link_l", (0, 0, 0.31), kTol);
  EXPECT_LINK_AT(*model, posed, "link_e", (0, 0, 0.58), kTol);
  EXPECT_LINK_AT(*model, posed, "link_u", (0.085, 0, 0.58), kTol);
  EXPECT_LINK_AT(*model, posed, "link_r", (0.355, 0, 0.64), kTol);  // the wrist point
  EXPECT_LINK_AT(*model, posed, "link_b", (0.355, 0, 0.64), kTol);
  EXPECT_LINK_AT(*model, posed, "link_t", (0.489, 0, 0.64), kTol);
  EXPECT_LINK_AT(*model, posed, "tool0", (0.500, 0, 0.64), kTol);
  for (const auto& l : model->linkNames())
  {
    if (l != "tool0")
    {
      EXPECT_TRUE(rotationNear(linkPose(*model, posed, l).linear(), Eigen::Matrix3d::Identity(), kTol)) << l;
    }
  }
  // tool0 (rpy -pi/2 -pi/2 -pi/2): z out of the flange along base x, x up, y along -y.
  Eigen::Matrix3d R_tool0;
  R_tool0 << 0, 0, 1, 0, -1, 0, 1, 0, 0;
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "tool0").linear(), R_tool0, 1e-6));

  // The geometry box: the base box rests on z = 0, and the flange disc ends at tool0.
  EXPECT_NEAR(posed.bounds_base.min().z(), 0.0, 1e-6);
  EXPECT_NEAR(posed.bounds_base.max().x(), 0.500, 1e-4);
}

TEST(ForwardKinematics, Sia5ShoulderTurnedAndArmLeaningForward)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  JointPositions q = sia5Zero();
  q["joint_s"] = M_PI / 2;
  q["joint_l"] = M_PI / 6;
  const PosedRobot posed = model->forwardKinematics(q);
  // Seen from link_l (at z 0.31) the wrist is at (0.355, 0, 0.33). Ry(30 deg) takes it to
  // (0.355 c + 0.33 s, 0, -0.355 s + 0.33 c) = (0.472439, 0, 0.108288); Rz(90 deg) turns x into y.
  EXPECT_LINK_AT(*model, posed, "link_e", (0, 0.135, 0.31 + 0.233827), 1e-6);  // 0.27 (s, c) turned
  EXPECT_LINK_AT(*model, posed, "link_r", (0, 0.472439, 0.418288), 1e-6);
  // The forearm points along Rz Ry x = (0, c, -s); tool0 is 0.145 along it.
  EXPECT_LINK_AT(*model, posed, "tool0", (0, 0.472439 + 0.125574, 0.418288 - 0.0725), 1e-6);
  Eigen::Matrix3d R_link_t;
  R_link_t << 0, -1, 0, 0.866025, 0, 0.5, -0.5, 0, 0.866025;
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "link_t").linear(), R_link_t, 1e-6));
}

TEST(ForwardKinematics, Sia5ForearmUpWristBackTurnedFlange)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  JointPositions q = sia5Zero();
  q["joint_u"] = M_PI / 2;   // axis -y: the forearm turns up
  q["joint_b"] = -M_PI / 2;  // axis -y: the wrist turns back to horizontal
  q["joint_t"] = 0.3;        // axis -x
  const PosedRobot posed = model->forwardKinematics(q);
  // link_u at (0.085, 0, 0.58); the wrist offset (0.27, 0, 0.06) turned by Ry(-90 deg) is (-0.06, 0, 0.27).
  EXPECT_LINK_AT(*model, posed, "link_r", (0.025, 0, 0.85), 1e-9);
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "link_r").linear(), Ry(-M_PI / 2), 1e-9));
  // link_b is back to the base orientation; the flange runs along +x again.
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "link_b").linear(), Eigen::Matrix3d::Identity(), 1e-9));
  EXPECT_LINK_AT(*model, posed, "link_t", (0.159, 0, 0.85), 1e-9);
  EXPECT_LINK_AT(*model, posed, "tool0", (0.170, 0, 0.85), 1e-9);
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "link_t").linear(), Rx(-0.3), 1e-9));
  Eigen::Matrix3d R_tool0_zero;
  R_tool0_zero << 0, 0, 1, 0, -1, 0, 1, 0, 0;
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "tool0").linear(), Rx(-0.3) * R_tool0_zero, 1e-6));
}

TEST(ForwardKinematics, Sia5WristRollThenBend)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  JointPositions q = sia5Zero();
  q["joint_r"] = M_PI / 2;  // axis -x: link_r's y axis turns to -z
  q["joint_b"] = M_PI / 2;  // about link_r's -y, which is now +z: the flange swings to +y
  const PosedRobot posed = model->forwardKinematics(q);
  EXPECT_LINK_AT(*model, posed, "link_b", (0.355, 0, 0.64), 1e-9);
  EXPECT_LINK_AT(*model, posed, "link_t", (0.355, 0.134, 0.64), 1e-9);
  EXPECT_LINK_AT(*model, posed, "tool0", (0.355, 0.145, 0.64), 1e-9);
}

TEST(ForwardKinematics, PlanarArmByHand)
{
  const auto model = RobotModel::fromUrdfString(kPlanarUrdf);
  {
    const PosedRobot posed = model->forwardKinematics({{"j1", M_PI / 2}, {"j2", -M_PI / 2}});
    EXPECT_LINK_AT(*model, posed, "l1", (0, 0, 0.5), kTol);
    EXPECT_LINK_AT(*model, posed, "l2", (0, 0.4, 0.5), kTol);
    EXPECT_LINK_AT(*model, posed, "tip", (0.3, 0.4, 0.5), kTol);
    EXPECT_TRUE(rotationNear(linkPose(*model, posed, "l1").linear(), Rz(M_PI / 2), kTol));
    EXPECT_TRUE(rotationNear(linkPose(*model, posed, "tip").linear(), Eigen::Matrix3d::Identity(), kTol));
  }
  {
    const PosedRobot posed = model->forwardKinematics({{"j1", M_PI / 4}, {"j2", M_PI / 2}});
    const double h = std::sqrt(0.5);
    EXPECT_LINK_AT(*model, posed, "l2", (0.4 * h, 0.4 * h, 0.5), kTol);
    EXPECT_LINK_AT(*model, posed, "tip", (0.4 * h - 0.3 * h, 0.4 * h + 0.3 * h, 0.5), kTol);
    EXPECT_TRUE(rotationNear(linkPose(*model, posed, "tip").linear(), Rz(3 * M_PI / 4), kTol));
  }
}

TEST(ForwardKinematics, JointOriginRollPitchYawIsFixedAxes)
{
  const auto model = RobotModel::fromUrdfString(kTreeUrdf);
  const PosedRobot posed = model->forwardKinematics({{"j1", 0.0}, {"j2", 0.0}, {"slide", 0.0}});
  const Eigen::Isometry3d& T = linkPose(*model, posed, "sensor");
  EXPECT_TRUE(positionNear(T.translation(), {0.1, 0.2, 0.3}, kTol));
  EXPECT_TRUE(rotationNear(T.linear(), Rz(0.3) * Ry(0.2) * Rx(0.1), 1e-12));
}

TEST(ForwardKinematics, PrismaticMovesAlongTheNormalisedAxis)
{
  const std::string urdf =
      robot(urdfLink("base") + urdfLink("carriage") + urdfLink("tool") +
            urdfJoint("rail", "prismatic", "base", "carriage",
                  R"(<origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="0 3 4"/>)"
                  R"(<limit lower="-1" upper="1" effort="1" velocity="1"/>)") +
            urdfJoint("tool_mount", "fixed", "carriage", "tool", R"(<origin xyz="0.1 0 0"/>)"));
  const auto model = RobotModel::fromUrdfString(urdf);
  const PosedRobot posed = model->forwardKinematics({{"rail", 0.5}});
  // Joint frame turned 90 deg about z: its y is base -x, its z is base z. 0.5 along (0, 0.6, 0.8).
  EXPECT_LINK_AT(*model, posed, "carriage", (1 - 0.3, 0, 0.4), 1e-9);
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "carriage").linear(), Rz(M_PI / 2), 1e-9));
  EXPECT_LINK_AT(*model, posed, "tool", (0.7, 0.1, 0.4), 1e-9);
  const PosedRobot back = model->forwardKinematics({{"rail", -0.25}});
  EXPECT_LINK_AT(*model, back, "carriage", (1 + 0.15, 0, -0.2), 1e-9);
}

TEST(ForwardKinematics, ContinuousJointTurnsPastAFullCircleWithoutWarning)
{
  const std::string urdf = robot(urdfLink("base") + urdfLink("wheel") +
                                 urdfJoint("spin", "continuous", "base", "wheel",
                                       R"(<axis xyz="1 1 0"/><limit effort="1" velocity="10"/>)"));
  const auto model = RobotModel::fromUrdfString(urdf);
  vsc_test::LogCapture log;
  const PosedRobot posed = model->forwardKinematics({{"spin", 7.0}});
  EXPECT_TRUE(log.warnings().empty());
  const Eigen::Vector3d axis = Eigen::Vector3d(1, 1, 0).normalized();
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "wheel").linear(),
                           Eigen::AngleAxisd(7.0 - 2 * M_PI, axis).toRotationMatrix(), 1e-9));
  // The axis itself stays put; x = (1, 0, 0) turns about it.
  const Eigen::Matrix3d R = linkPose(*model, posed, "wheel").linear();
  EXPECT_TRUE(positionNear(R * axis, axis, 1e-12));
  const double c = std::cos(7.0), s = std::sin(7.0);
  // Rodrigues: x' = x c + (k x x) s + k (k.x)(1 - c), with k = (1, 1, 0)/sqrt2, k x x = (0, 0, -1)/sqrt2.
  const Eigen::Vector3d x_turned(c + 0.5 * (1 - c), 0.5 * (1 - c), -s / std::sqrt(2.0));
  EXPECT_TRUE(positionNear(R * Eigen::Vector3d::UnitX(), x_turned, 1e-12));
}

TEST(ForwardKinematics, NonRootBaseFrame)
{
  RobotModelOptions options;
  options.base_frame = "l1";
  const auto model = RobotModel::fromUrdfString(kPlanarUrdf, options);
  const double q1 = 0.7, q2 = -0.4;
  const PosedRobot posed = model->forwardKinematics({{"j1", q1}, {"j2", q2}});
  EXPECT_TRUE(positionNear(linkPose(*model, posed, "l1").translation(), Eigen::Vector3d::Zero(), kTol));
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "l1").linear(), Eigen::Matrix3d::Identity(), kTol));
  // Seen from l1, the root is 0.5 below, turned by -q1; l1's own joint no longer moves anything else.
  EXPECT_LINK_AT(*model, posed, "base", (0, 0, -0.5), kTol);
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "base").linear(), Rz(-q1), kTol));
  EXPECT_LINK_AT(*model, posed, "l2", (0.4, 0, 0), kTol);
  EXPECT_LINK_AT(*model, posed, "tip", (0.4 + 0.3 * std::cos(q2), 0.3 * std::sin(q2), 0), kTol);

  // The SIA5 seen from link_s: tool0 is 0.31 lower than from base_link, and turning joint_s changes nothing.
  RobotModelOptions sia_options;
  sia_options.base_frame = "link_s";
  const auto sia5 = RobotModel::fromUrdfFile(kSia5Path, sia_options);
  JointPositions q = sia5Zero();
  q["joint_s"] = 1.0;
  const PosedRobot sia_posed = sia5->forwardKinematics(q);
  EXPECT_LINK_AT(*sia5, sia_posed, "tool0", (0.5, 0, 0.33), 1e-9);
  EXPECT_LINK_AT(*sia5, sia_posed, "base_link", (0, 0, -0.31), 1e-9);
  EXPECT_NEAR(sia_posed.bounds_base.min().z(), -0.31, 1e-6);
}

TEST(ForwardKinematics, ReusedOutputAndPosedGeometry)
{
  const std::string urdf =
      robot(urdfLink("base") +
            urdfLink("slider", R"(<visual><geometry><box size="0.2 0.4 0.6"/></geometry></visual>)") +
            urdfJoint("lift", "prismatic", "base", "slider",
                  R"(<origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="0" upper="2" effort="1" velocity="1"/>)"));
  const auto model = RobotModel::fromUrdfString(urdf);
  PosedRobot out;
  model->forwardKinematics({{"lift", 0.5}}, out);
  expectBox(out.bounds_base, {0.9, -0.2, 0.2}, {1.1, 0.2, 0.8}, 1e-6);
  model->forwardKinematics({{"lift", 1.5}}, out);
  ASSERT_EQ(out.T_base_link.size(), 2u);
  ASSERT_EQ(out.T_base_geometry.size(), 1u);
  expectBox(out.bounds_base, {0.9, -0.2, 1.2}, {1.1, 0.2, 1.8}, 1e-6);
  const TriangleMesh merged = out.mergedMesh(model->geometry());
  EXPECT_EQ(merged.triangles.size(), 12u);
  expectBox(merged.bounds(), {0.9, -0.2, 1.2}, {1.1, 0.2, 1.8}, 1e-6);
  EXPECT_NEAR(merged.surfaceArea(), 2.0 * (0.08 + 0.24 + 0.12), 1e-5);
}

// ---- Mimic joints -----------------------------------------------------------------------------------------

TEST(MimicJoints, MultiplierOffsetAndChains)
{
  const std::string urdf = robot(
      urdfLink("base") + urdfLink("a") + urdfLink("b") + urdfLink("c") + urdfLink("d") +
      urdfJoint("driver", "revolute", "base", "a",
            R"(<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>)") +
      urdfJoint("follower", "revolute", "base", "b",
            R"(<origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>)"
            R"(<mimic joint="driver" multiplier="2" offset="0.1"/>)") +
      urdfJoint("follower2", "revolute", "base", "c",
            R"(<origin xyz="2 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>)"
            R"(<mimic joint="follower" multiplier="0.5" offset="-0.3"/>)") +
      urdfJoint("gripper", "prismatic", "base", "d",
            R"(<origin xyz="3 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/>)"
            R"(<mimic joint="driver" multiplier="-0.25"/>)"));
  const auto model = RobotModel::fromUrdfString(urdf);
  EXPECT_EQ(model->activeJointNames(), std::vector<std::string>{"driver"});

  const double q = 0.4;
  const PosedRobot posed = model->forwardKinematics({{"driver", q}});
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "a").linear(), Rz(q), kTol));
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "b").linear(), Rz(2 * q + 0.1), kTol));
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "c").linear(), Rz(0.5 * (2 * q + 0.1) - 0.3), kTol));
  EXPECT_LINK_AT(*model, posed, "b", (1, 0, 0), kTol);
  EXPECT_LINK_AT(*model, posed, "d", (3 - 0.25 * q, 0, 0), kTol);

  // A position given for a mimic joint is ignored: it always follows its driver.
  const PosedRobot overridden = model->forwardKinematics({{"driver", q}, {"follower", -1.0}, {"gripper", 5.0}});
  EXPECT_TRUE(rotationNear(linkPose(*model, overridden, "b").linear(), Rz(2 * q + 0.1), kTol));
  EXPECT_LINK_AT(*model, overridden, "d", (3 - 0.25 * q, 0, 0), kTol);
}

TEST(MimicJoints, DefaultMultiplierIsOneAndOffsetZero)
{
  const auto model = RobotModel::fromUrdfString(kTreeUrdf);
  // slide_mimic has multiplier -1: the two fingers open symmetrically about arm2's x axis.
  const PosedRobot posed = model->forwardKinematics({{"j1", 0.0}, {"j2", 0.0}, {"slide", 0.02}});
  EXPECT_LINK_AT(*model, posed, "finger_l", (0.7, 0.02, 0.5), kTol);
  EXPECT_LINK_AT(*model, posed, "finger_r", (0.7, -0.02, 0.5), kTol);

  const std::string urdf =
      robot(urdfLink("base") + urdfLink("a") + urdfLink("b") +
            urdfJoint("driver", "continuous", "base", "a", R"(<axis xyz="0 0 1"/>)") +
            urdfJoint("copy", "continuous", "base", "b", R"(<axis xyz="0 0 1"/><mimic joint="driver"/>)"));
  const auto copy = RobotModel::fromUrdfString(urdf);
  const PosedRobot p = copy->forwardKinematics({{"driver", 1.25}});
  EXPECT_TRUE(rotationNear(linkPose(*copy, p, "b").linear(), Rz(1.25), kTol));
}

TEST(MimicJoints, UnknownJointIsAnErrorNamingIt)
{
  const std::string urdf =
      robot(urdfLink("base") + urdfLink("a") +
            urdfJoint("finger", "revolute", "base", "a",
                  R"(<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>)"
                  R"(<mimic joint="ghost_joint" multiplier="1"/>)"));
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(urdf), "ghost_joint", "finger", "unknown");
}

TEST(MimicJoints, CycleAndFixedTargetAreErrors)
{
  const std::string cycle = robot(
      urdfLink("base") + urdfLink("a") + urdfLink("b") +
      urdfJoint("ja", "continuous", "base", "a", R"(<axis xyz="0 0 1"/><mimic joint="jb"/>)") +
      urdfJoint("jb", "continuous", "base", "b", R"(<axis xyz="0 0 1"/><mimic joint="ja"/>)"));
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(cycle), "cycle");

  const std::string fixed_target = robot(
      urdfLink("base") + urdfLink("a") + urdfLink("b") + urdfJoint("weld", "fixed", "base", "a") +
      urdfJoint("jb", "continuous", "base", "b", R"(<axis xyz="0 0 1"/><mimic joint="weld"/>)"));
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(fixed_target), "jb", "weld", "fixed");
}

// ---- Link geometry ----------------------------------------------------------------------------------------

TEST(LinkGeometry, SeveralVisualsWithTheirOrigins)
{
  const std::string urdf = robot(
      urdfLink("base") +
      urdfLink("body",
           R"(<visual><origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/>)"
           R"(<geometry><box size="0.1 0.2 0.3"/></geometry></visual>)"
           R"(<visual><origin xyz="0 0 1"/><geometry><sphere radius="0.05"/></geometry></visual>)"
           R"(<visual><origin xyz="0 -2 0" rpy="1.5707963267948966 0 0"/>)"
           R"(<geometry><cylinder radius="0.1" length="0.6"/></geometry></visual>)") +
      urdfJoint("mount", "fixed", "base", "body", R"(<origin xyz="0 0 0.5"/>)"));
  const auto model = RobotModel::fromUrdfString(urdf);
  ASSERT_EQ(model->geometry().size(), 1u);
  const LinkGeometry& g = model->geometry()[0];
  EXPECT_EQ(g.link, "body");
  EXPECT_EQ(g.link_index, model->linkIndex("body"));
  // Box turned 90 deg about z: x in 1 +- 0.1, y in +- 0.05. Sphere at z 1. Cylinder turned to lie along -y
  // (roll +90 deg takes z to -y) centred at y = -2: y in -2 +- 0.3, z in +- 0.1.
  expectBox(g.mesh.bounds(), {-0.1, -2.3, -0.15}, {1.1, 0.05, 1.05}, 1e-6);
  const double box_area = 2.0 * (0.02 + 0.06 + 0.03);
  const double cylinder_area = 2 * M_PI * 0.1 * 0.6 + 2 * M_PI * 0.01;
  const double sphere_area = 4 * M_PI * 0.0025;
  EXPECT_NEAR(g.mesh.surfaceArea(), box_area + cylinder_area + sphere_area, 0.02 * (cylinder_area + sphere_area));
  EXPECT_GT(g.mesh.surfaceArea(), box_area + 0.97 * (cylinder_area + sphere_area));
  EXPECT_EQ(model->triangleCount(), g.mesh.triangles.size());

  // Posed: the link frame is 0.5 above the base.
  const PosedRobot posed = model->forwardKinematics({});
  expectBox(posed.bounds_base, {-0.1, -2.3, 0.35}, {1.1, 0.05, 1.55}, 1e-6);
}

TEST(LinkGeometry, PrimitiveSizesAndOutwardNormals)
{
  const std::string urdf = robot(
      urdfLink("base") + urdfLink("box", R"(<visual><geometry><box size="0.3 0.2 0.1"/></geometry></visual>)") +
      urdfLink("cyl", R"(<visual><geometry><cylinder radius="0.04" length="0.5"/></geometry></visual>)") +
      urdfLink("ball", R"(<visual><geometry><sphere radius="0.125"/></geometry></visual>)") +
      urdfJoint("jb", "fixed", "base", "box") + urdfJoint("jc", "fixed", "base", "cyl") +
      urdfJoint("js", "fixed", "base", "ball"));
  RobotModelOptions options;
  options.cylinder_segments = 16;
  const auto model = RobotModel::fromUrdfString(urdf, options);
  ASSERT_EQ(model->geometry().size(), 3u);

  const LinkGeometry* box = geometryOf(*model, "box");
  ASSERT_NE(box, nullptr);
  expectBox(box->mesh.bounds(), {-0.15, -0.1, -0.05}, {0.15, 0.1, 0.05}, 1e-6);
  EXPECT_NEAR(box->mesh.surfaceArea(), 2.0 * (0.06 + 0.02 + 0.03), 1e-6);
  EXPECT_TRUE(vsc_test::normalsPointOutwards(box->mesh));

  const LinkGeometry* cyl = geometryOf(*model, "cyl");
  ASSERT_NE(cyl, nullptr);
  expectBox(cyl->mesh.bounds(), {-0.04, -0.04, -0.25}, {0.04, 0.04, 0.25}, 1e-6);
  EXPECT_EQ(cyl->mesh.triangles.size(), 4u * 16u);  // side pairs and two cap fans
  EXPECT_TRUE(vsc_test::normalsPointOutwards(cyl->mesh));

  const LinkGeometry* ball = geometryOf(*model, "ball");
  ASSERT_NE(ball, nullptr);
  expectBox(ball->mesh.bounds(), {-0.125, -0.125, -0.125}, {0.125, 0.125, 0.125}, 1e-6);
  EXPECT_NEAR(ball->mesh.surfaceArea(), 4 * M_PI * 0.125 * 0.125, 0.03 * 4 * M_PI * 0.125 * 0.125);
  EXPECT_TRUE(vsc_test::normalsPointOutwards(ball->mesh));
}

TEST(LinkGeometry, CoarseCylindersHaveFewerSidesWithinTheCoarseError)
{
  const std::string urdf = robot(
      urdfLink("base") + urdfLink("wide", R"(<visual><geometry><cylinder radius="0.06" length="0.2"/></geometry></visual>)") +
      urdfLink("thin", R"(<visual><geometry><cylinder radius="0.01" length="0.1"/></geometry></visual>)") +
      urdfJoint("jw", "fixed", "base", "wide") + urdfJoint("jt", "fixed", "base", "thin"));
  RobotModelOptions options;  // 32 sides
  options.coarse_mesh_error_m = 0.003;
  const auto model = RobotModel::fromUrdfString(urdf, options);
  for (const auto& [name, radius, length] : {std::make_tuple("wide", 0.06, 0.2), std::make_tuple("thin", 0.01, 0.1)})
  {
    const LinkGeometry* g = geometryOf(*model, name);
    ASSERT_NE(g, nullptr) << name;
    ASSERT_FALSE(g->coarse_mesh.empty()) << name;
    EXPECT_LT(g->coarse_mesh.triangles.size(), g->mesh.triangles.size()) << name;
    EXPECT_TRUE(vsc_test::normalsPointOutwards(g->coarse_mesh)) << name;
    expectBox(g->coarse_mesh.bounds(), {-radius, -radius, -length / 2}, {radius, radius, length / 2},
              options.coarse_mesh_error_m + 1e-6);
    // Every edge of the side lies between the surface and the coarse error inside it.
    for (const auto& t : g->coarse_mesh.triangles)
      for (int k = 0; k < 3; ++k)
      {
        const Eigen::Vector3f a = g->coarse_mesh.vertices[t[k]], b = g->coarse_mesh.vertices[t[(k + 1) % 3]];
        if (std::abs(a.z() - b.z()) > 1e-6f)
          continue;  // along the axis, or a cap's spoke
        const Eigen::Vector3f m = 0.5f * (a + b);
        const double r = std::hypot(m.x(), m.y());
        if (r < 0.75 * radius)
          continue;  // a spoke of a cap fan
        EXPECT_LE(r, radius + 1e-6) << name;
        EXPECT_GE(r, radius - options.coarse_mesh_error_m - 1e-6) << name;
      }
  }
  options.coarse_mesh_error_m = 0.01;  // the default: as wide as the thin one's radius
  const auto coarser = RobotModel::fromUrdfString(urdf, options);
  EXPECT_FALSE(geometryOf(*coarser, "wide")->coarse_mesh.empty());
  EXPECT_TRUE(geometryOf(*coarser, "thin")->coarse_mesh.empty()) << "a cylinder no wider than the error keeps its sides";
  options.coarse_mesh_error_m = 0.0;
  EXPECT_TRUE(geometryOf(*RobotModel::fromUrdfString(urdf, options), "wide")->coarse_mesh.empty())
      << "no coarse error, no coarse mesh";
}

// A mesh visual gets a copy for the virtual scans, simplified to scan_mesh_error_m: between the calibration's mesh
// and the coarse one, on the same surface. Boxes, cylinders and spheres are scanned as they are.
TEST(LinkGeometry, MeshesGetAScanCopyWithinTheScanError)
{
  if (!meshSimplificationAvailable())
    GTEST_SKIP() << "built without meshoptimizer";
  const double radius = 0.1;
  const TriangleMesh sphere = makeSphere(radius, 80, 160);
  std::vector<vsc_test::Tri> tris;  // as an STL file holds it: every triangle with corners of its own
  for (const auto& t : sphere.triangles)
    tris.push_back({sphere.vertices[t[0]], sphere.vertices[t[1]], sphere.vertices[t[2]]});
  TempDir dir;
  writeFile(dir.file("ball.stl"), vsc_test::binaryStl(tris));
  const std::string urdf = robot(urdfLink("base") + urdfLink("ball", meshVisual("file://" + dir.file("ball.stl"))) +
                                 urdfLink("cyl", R"(<visual><geometry><cylinder radius="0.06" length="0.2"/></geometry></visual>)") +
                                 urdfJoint("jb", "fixed", "base", "ball") + urdfJoint("jc", "fixed", "base", "cyl"));
  RobotModelOptions options;
  options.mesh_simplification_m = 0.0002;
  const auto model = RobotModel::fromUrdfString(urdf, options);
  const LinkGeometry* ball = geometryOf(*model, "ball");
  ASSERT_NE(ball, nullptr);
  ASSERT_FALSE(ball->scan_mesh.empty());
  ASSERT_FALSE(ball->coarse_mesh.empty());
  EXPECT_LT(ball->scan_mesh.triangles.size(), ball->mesh.triangles.size() / 2);
  EXPECT_GT(ball->scan_mesh.triangles.size(), ball->coarse_mesh.triangles.size());
  double worst = 0.0;
  for (const auto& v : ball->scan_mesh.vertices)
    worst = std::max(worst, std::abs(v.norm() - radius));
  EXPECT_LT(worst, 2.0 * options.scan_mesh_error_m);  // meshoptimizer's metric, with a factor for the curvature
  EXPECT_NEAR(ball->scan_mesh.surfaceArea(), ball->mesh.surfaceArea(), 0.02 * ball->mesh.surfaceArea());
  EXPECT_TRUE(geometryOf(*model, "cyl")->scan_mesh.empty()) << "a cylinder is scanned as it is";

  // A scan renders the scan copy, a refinement the calibration's mesh.
  const PosedRobot posed = model->forwardKinematics(JointPositions{});
  TriangleScene scan, full;
  scan.addRobot(*model, posed, MeshDetail::Scan);
  full.addRobot(*model, posed);
  auto sceneOf = [&](const TriangleMesh& ball_mesh) {  // the scene's count leaves out degenerate triangles
    TriangleScene s;
    s.add(ball_mesh, Eigen::Isometry3f::Identity(), 0);
    s.add(geometryOf(*model, "cyl")->mesh, Eigen::Isometry3f::Identity(), 0);
    return s.size();
  };
  EXPECT_EQ(scan.size(), sceneOf(ball->scan_mesh));
  EXPECT_EQ(full.size(), sceneOf(ball->mesh));
  EXPECT_LT(scan.size(), full.size() / 2);

  options.scan_mesh_error_m = 0.0;
  EXPECT_TRUE(geometryOf(*RobotModel::fromUrdfString(urdf, options), "ball")->scan_mesh.empty())
      << "no scan error, no scan copy";
}

TEST(LinkGeometry, CollisionGeometryOption)
{
  const std::string urdf =
      robot(urdfLink("base") +
            urdfLink("body", R"(<visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>)"
                             R"(<collision><origin xyz="0 0 0.5"/>)"
                             R"(<geometry><box size="0.4 0.4 0.4"/></geometry></collision>)"
                             R"(<collision><origin xyz="0 0 -0.5"/>)"
                             R"(<geometry><sphere radius="0.1"/></geometry></collision>)") +
            urdfLink("visual_only", R"(<visual><geometry><sphere radius="0.3"/></geometry></visual>)") +
            urdfJoint("j", "fixed", "base", "body") + urdfJoint("k", "fixed", "base", "visual_only"));
  const auto visual = RobotModel::fromUrdfString(urdf);
  ASSERT_EQ(visual->geometry().size(), 2u);
  expectBox(geometryOf(*visual, "body")->mesh.bounds(), {-0.05, -0.05, -0.05}, {0.05, 0.05, 0.05}, 1e-6);

  RobotModelOptions options;
  options.use_collision = true;
  const auto collision = RobotModel::fromUrdfString(urdf, options);
  ASSERT_EQ(collision->geometry().size(), 1u);  // visual_only has no collision geometry
  const LinkGeometry* body = geometryOf(*collision, "body");
  ASSERT_NE(body, nullptr);
  // Both collision elements: the box around z 0.5, the sphere around z -0.5.
  expectBox(body->mesh.bounds(), {-0.2, -0.2, -0.6}, {0.2, 0.2, 0.7}, 1e-6);
  EXPECT_EQ(geometryOf(*collision, "visual_only"), nullptr);
}

TEST(LinkGeometry, MeshScaleAndOrigin)
{
  TempDir dir;
  writeFile(dir.file("tet.stl"), tetStl());
  {
    const auto model = RobotModel::fromUrdfString(oneMeshRobot(dir.file("tet.stl"), "2 3 4"));
    const LinkGeometry* g = geometryOf(*model, "part");
    ASSERT_NE(g, nullptr);
    expectBox(g->mesh.bounds(), {0, 0, 0}, {0.2, 0.6, 1.2}, 1e-6);
    EXPECT_TRUE(vsc_test::normalsPointOutwards(g->mesh));
  }
  {
    // A mirroring scale keeps the faces pointing outwards.
    const auto model = RobotModel::fromUrdfString(oneMeshRobot(dir.file("tet.stl"), "-1 1 1"));
    const LinkGeometry* g = geometryOf(*model, "part");
    ASSERT_NE(g, nullptr);
    expectBox(g->mesh.bounds(), {-0.1, 0, 0}, {0, 0.2, 0.3}, 1e-6);
    EXPECT_TRUE(vsc_test::normalsPointOutwards(g->mesh));
  }
  {
    // The scale applies in the mesh frame, before the visual origin.
    const std::string urdf =
        robot(urdfLink("root") +
              urdfLink("part", "<visual><origin xyz=\"0 0 1\" rpy=\"0 0 1.5707963267948966\"/>"
                               "<geometry><mesh filename=\"" +
                               dir.file("tet.stl") + "\" scale=\"10 1 1\"/></geometry></visual>") +
              urdfJoint("mount", "fixed", "root", "part"));
    const auto model = RobotModel::fromUrdfString(urdf);
    const LinkGeometry* g = geometryOf(*model, "part");
    ASSERT_NE(g, nullptr);
    // Scaled legs (1.0, 0.2, 0.3); turned 90 deg about z, x becomes y and y becomes -x.
    expectBox(g->mesh.bounds(), {-0.2, 0, 1}, {0, 1.0, 1.3}, 1e-6);
  }
}

// ---- Mesh URIs --------------------------------------------------------------------------------------------

TEST(MeshUris, PackageThroughExplicitMapping)
{
  TempDir dir;
  writeFile(dir.file("somewhere/fixture_pkg/meshes/tet.stl"), tetStl());
  RobotModelOptions options;
  options.package_dirs["vsc_fixture_pkg"] = dir.file("somewhere/fixture_pkg");
  const auto model = RobotModel::fromUrdfString(oneMeshRobot("package://vsc_fixture_pkg/meshes/tet.stl"), options);
  expectTetOnPart(*model);
  EXPECT_EQ(RobotModel::resolveUri("package://vsc_fixture_pkg/meshes/tet.stl", "", options),
            dir.file("somewhere/fixture_pkg/meshes/tet.stl"));
  EXPECT_EQ(RobotModel::resolveUri("package://vsc_fixture_pkg/meshes/other.stl", "", options), "");
}

TEST(MeshUris, PackageThroughRosPackagePath)
{
  TempDir dir;
  const auto package_xml = [](const std::string& name) {
    return "<?xml version=\"1.0\"?>\n<package format=\"2\">\n  <name>" + name +
           "</name>\n  <version>0.0.0</version>\n</package>\n";
  };
  // A package in a directory of its own name, one in a checkout named otherwise, and one nested a level down.
  writeFile(dir.file("ws/src/vsc_rpp_pkg/package.xml"), package_xml("vsc_rpp_pkg"));
  writeFile(dir.file("ws/src/vsc_rpp_pkg/meshes/tet.stl"), tetStl(1.0f));
  writeFile(dir.file("ws/src/checkout-main/package.xml"), package_xml("vsc_renamed_pkg"));
  writeFile(dir.file("ws/src/checkout-main/meshes/tet.stl"), tetStl(2.0f));
  writeFile(dir.file("ws/src/group/vsc_nested_pkg/package.xml"), package_xml("vsc_nested_pkg"));
  writeFile(dir.file("ws/src/group/vsc_nested_pkg/tet.stl"), tetStl(3.0f));
  writeFile(dir.file("ws/src/unrelated/package.xml"), package_xml("unrelated"));
  ScopedRosPackagePath env(dir.file("does_not_exist") + "::" + dir.file("ws/src"));

  {
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("package://vsc_rpp_pkg/meshes/tet.stl"));
    expectTetOnPart(*model, 1.0);
  }
  {
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("package://vsc_renamed_pkg/meshes/tet.stl"));
    expectTetOnPart(*model, 2.0);
  }
  {
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("package://vsc_nested_pkg/tet.stl"));
    expectTetOnPart(*model, 3.0);
  }
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(oneMeshRobot("package://vsc_absent_pkg/meshes/tet.stl")), "'part'",
                     "package://vsc_absent_pkg/meshes/tet.stl");
}

TEST(MeshUris, PackageThroughResolverAndPrecedence)
{
  TempDir dir;
  writeFile(dir.file("mapped/tet.stl"), tetStl(1.0f));
  writeFile(dir.file("resolved/tet.stl"), tetStl(2.0f));
  writeFile(dir.file("rpp/vsc_prec_pkg/package.xml"), "<package><name>vsc_prec_pkg</name></package>");
  writeFile(dir.file("rpp/vsc_prec_pkg/tet.stl"), tetStl(3.0f));
  ScopedRosPackagePath env(dir.file("rpp"));

  std::vector<std::string> asked;
  RobotModelOptions options;
  options.package_resolver = [&](const std::string& package) -> std::string {
    asked.push_back(package);
    return package == "vsc_prec_pkg" ? dir.file("resolved") : "";
  };
  {
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("package://vsc_prec_pkg/tet.stl"), options);
    expectTetOnPart(*model, 2.0);  // the resolver wins over ROS_PACKAGE_PATH
    EXPECT_EQ(asked, std::vector<std::string>{"vsc_prec_pkg"});
  }
  {
    options.package_dirs["vsc_prec_pkg"] = dir.file("mapped");
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("package://vsc_prec_pkg/tet.stl"), options);
    expectTetOnPart(*model, 1.0);  // an explicit mapping wins over both
  }
  {
    RobotModelOptions unknown;
    unknown.package_resolver = [](const std::string&) { return std::string(); };
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("package://vsc_prec_pkg/tet.stl"), unknown);
    expectTetOnPart(*model, 3.0);  // a resolver that does not know it falls back to ROS_PACKAGE_PATH
  }
}

// A description used outside a ROS workspace (downloaded, copied, not built): package:// meshes are found beside
// the URDF file, in an ancestor named as the package or declaring it, or in a directory of its name next to one.
TEST(MeshUris, PackageBesideTheUrdfFileOutsideAWorkspace)
{
  TempDir dir;
  ScopedRosPackagePath env(dir.file("empty_path"));
  // The URDF inside the package's own directory, without a package.xml.
  writeFile(dir.file("downloads/vsc_beside_pkg/urdf/robot.urdf"),
            oneMeshRobot("package://vsc_beside_pkg/meshes/tet.stl"));
  writeFile(dir.file("downloads/vsc_beside_pkg/meshes/tet.stl"), tetStl(1.0f));
  // A checkout named otherwise whose package.xml declares the package.
  writeFile(dir.file("checkout-main/package.xml"), "<package><name>vsc_declared_pkg</name></package>");
  writeFile(dir.file("checkout-main/urdf/robot.urdf"), oneMeshRobot("package://vsc_declared_pkg/meshes/tet.stl"));
  writeFile(dir.file("checkout-main/meshes/tet.stl"), tetStl(2.0f));
  // A URDF of one package naming the meshes of a sibling package of the same source tree.
  writeFile(dir.file("ws/src/vsc_moveit/config/robot.urdf"),
            oneMeshRobot("package://vsc_support_pkg/meshes/tet.stl"));
  writeFile(dir.file("ws/src/vsc_support_pkg/meshes/tet.stl"), tetStl(3.0f));
  // The package is there but not the mesh: not resolved, and the message says where it was looked for.
  writeFile(dir.file("ws/src/vsc_moveit/config/missing.urdf"),
            oneMeshRobot("package://vsc_support_pkg/meshes/no.stl"));

  expectTetOnPart(*RobotModel::fromUrdfFile(dir.file("downloads/vsc_beside_pkg/urdf/robot.urdf")), 1.0);
  expectTetOnPart(*RobotModel::fromUrdfFile(dir.file("checkout-main/urdf/robot.urdf")), 2.0);
  expectTetOnPart(*RobotModel::fromUrdfFile(dir.file("ws/src/vsc_moveit/config/robot.urdf")), 3.0);
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfFile(dir.file("ws/src/vsc_moveit/config/missing.urdf")),
                     "package://vsc_support_pkg/meshes/no.stl", "beside the URDF file");
  // A URDF given as a string (robot_description) has no file to look beside.
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(oneMeshRobot("package://vsc_beside_pkg/meshes/tet.stl")),
                     "package://vsc_beside_pkg/meshes/tet.stl", "'part'");
}

TEST(MeshUris, ASymbolicLinkToAUrdfFindsTheMeshesBesideItsTarget)
{
  TempDir dir;
  ScopedRosPackagePath env(dir.file("empty_path"));
  // A description as a simulator ships it: a relative path and a package:// URI whose package is a directory beside
  // the URDF (pybullet_data's panda.urdf names "package://meshes/...").
  writeFile(dir.file("descriptions/arm/arm.urdf"), oneMeshRobot("meshes/tet.stl"));
  writeFile(dir.file("descriptions/arm/beside.urdf"), oneMeshRobot("package://meshes/tet.stl"));
  writeFile(dir.file("descriptions/arm/meshes/tet.stl"), tetStl(2.0f));
  writeFile(dir.file("work/keep"), "");
  ASSERT_EQ(symlink(dir.file("descriptions/arm/arm.urdf").c_str(), dir.file("work/robot.urdf").c_str()), 0);
  ASSERT_EQ(symlink(dir.file("descriptions/arm/beside.urdf").c_str(), dir.file("work/beside.urdf").c_str()), 0);
  expectTetOnPart(*RobotModel::fromUrdfFile(dir.file("work/robot.urdf")), 2.0);
  expectTetOnPart(*RobotModel::fromUrdfFile(dir.file("work/beside.urdf")), 2.0);
  // Beside the link comes first.
  writeFile(dir.file("work/meshes/tet.stl"), tetStl(3.0f));
  expectTetOnPart(*RobotModel::fromUrdfFile(dir.file("work/robot.urdf")), 3.0);
  // A copy of the file is not a link: only its own directory counts.
  writeFile(dir.file("copy/robot.urdf"), oneMeshRobot("meshes/tet.stl"));
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfFile(dir.file("copy/robot.urdf")), "meshes/tet.stl");
}

TEST(MeshUris, FileUriAbsoluteAndRelativePaths)
{
  TempDir dir;
  writeFile(dir.file("meshes/tet.stl"), tetStl());
  {
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("file://" + dir.file("meshes/tet.stl")));
    expectTetOnPart(*model);
  }
  {
    const auto model = RobotModel::fromUrdfString(oneMeshRobot(dir.file("meshes/tet.stl")));
    expectTetOnPart(*model);
  }
  {
    // Relative to the URDF file's directory, not to the working directory.
    writeFile(dir.file("robot/description/robot.urdf"), oneMeshRobot("../../meshes/tet.stl"));
    const auto model = RobotModel::fromUrdfFile(dir.file("robot/description/robot.urdf"));
    expectTetOnPart(*model);
    writeFile(dir.file("robot/meshes/local.stl"), tetStl(2.0f));
    writeFile(dir.file("robot/robot.urdf"), oneMeshRobot("meshes/local.stl"));
    expectTetOnPart(*RobotModel::fromUrdfFile(dir.file("robot/robot.urdf")), 2.0);
  }
  {
    // From a string, urdf_dir anchors relative paths.
    const auto model = RobotModel::fromUrdfString(oneMeshRobot("meshes/tet.stl"), {}, dir.path());
    expectTetOnPart(*model);
  }
  EXPECT_EQ(RobotModel::resolveUri("file://" + dir.file("meshes/tet.stl"), "", {}), dir.file("meshes/tet.stl"));
  EXPECT_EQ(RobotModel::resolveUri(dir.file("meshes/tet.stl"), "/elsewhere", {}), dir.file("meshes/tet.stl"));
  EXPECT_EQ(RobotModel::resolveUri("meshes/tet.stl", dir.path(), {}), dir.path() + "/meshes/tet.stl");
  EXPECT_EQ(RobotModel::resolveUri("file://" + dir.file("meshes/none.stl"), "", {}), "");
  EXPECT_EQ(RobotModel::resolveUri("http://example.com/tet.stl", dir.path(), {}), "");
}

// ---- Bad input --------------------------------------------------------------------------------------------

TEST(BadInput, MissingUrdfFileNamesIt)
{
  TempDir dir;
  const std::string path = dir.file("no_robot_here.urdf");
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfFile(path), path, "cannot be opened");
}

TEST(BadInput, InvalidUrdf)
{
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString("this is not xml"), "invalid URDF");
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString("<robot name=\"r\"><link name=\"a\">"), "invalid URDF");
  // Well-formed XML, but a joint names a link that does not exist.
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(robot(urdfLink("a") + urdfJoint("j", "fixed", "a", "missing_link"))),
                     "invalid URDF");

  TempDir dir;
  writeFile(dir.file("broken.urdf"), "<robot name=\"r\"><link name=\"a\"></robot");
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfFile(dir.file("broken.urdf")), dir.file("broken.urdf"), "invalid URDF");
  writeFile(dir.file("zero_bytes.urdf"), "");
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfFile(dir.file("zero_bytes.urdf")), dir.file("zero_bytes.urdf"), "is empty");
}

// A xacro file parses as XML, and urdfdom would skip its macros: the robot would come out with only its plain links.
TEST(BadInput, XacroFileIsNamedAsAXacroFile)
{
  const std::string macro =
      "<robot xmlns:xacro=\"http://www.ros.org/wiki/xacro\" name=\"arm\">\n"
      "  <xacro:macro name=\"seg\" params=\"name\"><link name=\"${name}\"/></xacro:macro>\n"
      "  <link name=\"base_link\"/>\n  <xacro:seg name=\"a\"/>\n</robot>\n";
  TempDir dir;
  writeFile(dir.file("arm.urdf.xacro"), macro);
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfFile(dir.file("arm.urdf.xacro")), dir.file("arm.urdf.xacro"), "xacro file",
                     "<xacro:macro", "rosrun xacro xacro");
  // Substitutions alone are xacro's too.
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(robot("<link name=\"${prefix}base\"/>")), "xacro file", "${prefix}");
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(robot(urdfLink("a") +
                                                      "<link name=\"b\"><visual><geometry><mesh filename=\"$(find "
                                                      "arm)/b.stl\"/></geometry></visual></link>")),
                     "xacro file", "$(find");
  // What xacro writes is a URDF: the namespace declaration and the words in a comment are no xacro.
  const auto model = RobotModel::fromUrdfString(
      "<?xml version=\"1.0\"?>\n<!-- generated by xacro from <xacro:seg> with ${name} -->\n"
      "<robot xmlns:xacro=\"http://www.ros.org/wiki/xacro\" name=\"arm\"><link name=\"base_link\"/></robot>");
  EXPECT_EQ(model->rootLink(), "base_link");
}

TEST(BadInput, ZeroJointAxis)
{
  const std::string urdf =
      robot(urdfLink("base") + urdfLink("a") +
            urdfJoint("stuck", "revolute", "base", "a",
                  R"(<axis xyz="0 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/>)"));
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(urdf), "'stuck'", "zero axis");
}

TEST(BadInput, MissingMeshNamesLinkAndUri)
{
  TempDir dir;
  const std::string uri = dir.file("meshes/missing.stl");
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(oneMeshRobot(uri)), "link 'part'", uri);
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(oneMeshRobot("package://vsc_no_such_pkg/a.stl")), "link 'part'",
                     "package://vsc_no_such_pkg/a.stl");
  writeFile(dir.file("robot.urdf"), oneMeshRobot("meshes/missing_rel.stl"));
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfFile(dir.file("robot.urdf")), dir.file("robot.urdf"), "link 'part'",
                     "meshes/missing_rel.stl");
}

TEST(BadInput, SkipMissingMeshesWarnsAndSkipsTheLink)
{
  TempDir dir;
  writeFile(dir.file("tet.stl"), tetStl());
  const std::string urdf =
      robot(urdfLink("root") + urdfLink("part", meshVisual(dir.file("tet.stl"))) +
            urdfLink("ghost", meshVisual("package://vsc_no_such_pkg/ghost.stl")) +
            urdfJoint("mount", "fixed", "root", "part") +
            urdfJoint("hinge", "revolute", "root", "ghost",
                  R"(<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>)"));
  RobotModelOptions options;
  options.skip_missing_meshes = true;
  vsc_test::LogCapture log;
  std::shared_ptr<RobotModel> model;
  ASSERT_NO_THROW(model = RobotModel::fromUrdfString(urdf, options));
  ASSERT_EQ(log.warnings().size(), 1u);
  EXPECT_NE(log.warnings()[0].find("'ghost'"), std::string::npos) << log.warnings()[0];
  EXPECT_NE(log.warnings()[0].find("package://vsc_no_such_pkg/ghost.stl"), std::string::npos) << log.warnings()[0];
  EXPECT_NE(log.warnings()[0].find("skipped"), std::string::npos) << log.warnings()[0];
  EXPECT_EQ(geometryOf(*model, "ghost"), nullptr);
  expectTetOnPart(*model);
  // The skipped link still has a frame and a joint.
  EXPECT_EQ(model->activeJointNames(), std::vector<std::string>{"hinge"});
  const PosedRobot posed = model->forwardKinematics({{"hinge", 0.5}});
  EXPECT_TRUE(rotationNear(linkPose(*model, posed, "ghost").linear(), Rz(0.5), kTol));

  // Without the option the same URDF fails.
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(urdf), "link 'ghost'", "package://vsc_no_such_pkg/ghost.stl");
}

TEST(BadInput, CorruptMeshFile)
{
  TempDir dir;
  std::string garbage;
  for (int i = 0; i < 500; ++i)
    garbage.push_back(static_cast<char>((i * 37 + 11) % 256));
  writeFile(dir.file("corrupt.stl"), garbage);
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(oneMeshRobot(dir.file("corrupt.stl"))), "link 'part'",
                     dir.file("corrupt.stl"), "assimp cannot read it");

  // With skip_missing_meshes a mesh that cannot be read is skipped too.
  RobotModelOptions options;
  options.skip_missing_meshes = true;
  vsc_test::LogCapture log;
  const auto model = RobotModel::fromUrdfString(oneMeshRobot(dir.file("corrupt.stl")), options);
  EXPECT_TRUE(model->geometry().empty());
  EXPECT_EQ(log.countContaining("corrupt.stl"), 1u);
}

TEST(BadInput, EmptyMeshFile)
{
  TempDir dir;
  writeFile(dir.file("zero_bytes.stl"), "");
  EXPECT_INPUT_ERROR(RobotModel::fromUrdfString(oneMeshRobot(dir.file("zero_bytes.stl"))), "link 'part'",
                     dir.file("zero_bytes.stl"), "file is empty");
}

TEST(BadInput, NonFiniteJointPosition)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  JointPositions q = sia5Zero();
  q["joint_u"] = std::nan("");
  EXPECT_INPUT_ERROR(model->forwardKinematics(q), "joint_u", "non-finite");
  q["joint_u"] = 0.0;
  q["joint_t"] = -std::numeric_limits<double>::infinity();
  EXPECT_INPUT_ERROR(model->forwardKinematics(q), "joint_t", "non-finite");
}

TEST(BadInput, MissingJointsAreAllNamed)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  try
  {
    model->forwardKinematics({{"joint_s", 0.0}, {"joint_l", 0.1}, {"joint_b", 0.2}});
    FAIL() << "expected InputError";
  }
  catch (const InputError& e)
  {
    const std::string what = e.what();
    for (const std::string missing : {"joint_e", "joint_u", "joint_r", "joint_t"})
      EXPECT_NE(what.find(missing), std::string::npos) << what << " lacks " << missing;
    for (const std::string given : {"joint_s", "joint_l", "joint_b"})
      EXPECT_EQ(what.find(given), std::string::npos) << what << " names the given " << given;
  }
  EXPECT_INPUT_ERROR(model->forwardKinematics({}), "joint_s", "joint_l", "joint_e", "joint_u", "joint_r", "joint_b",
                     "joint_t");
}

TEST(BadInput, ExtraJointNamesAreIgnored)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  JointPositions q = sia5Zero();
  q["gripper_finger_joint"] = 0.04;
  q["conveyor"] = std::nan("");  // not even checked: the model does not use it
  vsc_test::LogCapture log;
  PosedRobot posed;
  ASSERT_NO_THROW(posed = model->forwardKinematics(q));
  EXPECT_TRUE(log.warnings().empty());
  EXPECT_LINK_AT(*model, posed, "tool0", (0.5, 0, 0.64), 1e-9);
}

TEST(BadInput, PositionOutsideLimitsOnlyWarnsOnce)
{
  const auto model = RobotModel::fromUrdfFile(kSia5Path);
  vsc_test::LogCapture log;
  JointPositions q = sia5Zero();
  q["joint_l"] = 1.9199;  // exactly on the limit
  model->forwardKinematics(q);
  EXPECT_TRUE(log.warnings().empty());

  q["joint_l"] = 2.5;  // beyond the 1.9199 rad limit
  PosedRobot posed;
  ASSERT_NO_THROW(posed = model->forwardKinematics(q));
  ASSERT_EQ(log.warnings().size(), 1u);
  EXPECT_NE(log.warnings()[0].find("joint_l"), std::string::npos) << log.warnings()[0];
  EXPECT_NE(log.warnings()[0].find("limits"), std::string::npos) << log.warnings()[0];
  // The position is used as given, not clamped: the wrist (0.355, 0, 0.33) above link_l turned by Ry(2.5).
  const double c = std::cos(2.5), s = std::sin(2.5);
  EXPECT_LINK_AT(*model, posed, "link_r", (0.355 * c + 0.33 * s, 0, 0.31 - 0.355 * s + 0.33 * c), 1e-9);

  q["joint_l"] = 2.6;
  model->forwardKinematics(q);
  EXPECT_EQ(log.countContaining("joint_l"), 1u);  // once per joint
  q["joint_u"] = -1.6;  // below -1.5708
  model->forwardKinematics(q);
  EXPECT_EQ(log.countContaining("joint_u"), 1u);
  EXPECT_EQ(log.warnings().size(), 2u);
}

int main(int argc, char** argv)
{
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
