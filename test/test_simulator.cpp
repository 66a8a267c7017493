// Tests of the simulated Kinect V2: the organized output, NaN for misses, the valid range, the
// ground-truth robot mask, the noise model against the published fit, and determinism for a seed.
// Most scenes are a single large thin box facing the camera, with the cell's table, floor, wall and
// clutter switched off, so the true depth of every pixel is known analytically.
#include "virtual_sensor_calibration/sim/kinect_simulator.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

using namespace virtual_sensor_calibration;

namespace
{
constexpr double kDepthTolM = 0.5e-3;
constexpr double kPlaneHalfThicknessM = 0.005;

/// A robot whose only link is a 20 x 20 x 0.01 m box in the base xy plane: its front face, z = -0.005,
/// faces a camera on the -z side.
const char* kWallUrdf = R"(<?xml version="1.0"?>
<robot name="wall">
  <link name="base_link">
    <visual><geometry><box size="20 20 0.01"/></geometry></visual>
  </link>
</robot>)";

/// A robot whose only link is a 0.3 m cube at the origin.
const char* kCubeUrdf = R"(<?xml version="1.0"?>
<robot name="cube">
  <link name="base_link">
    <visual><geometry><box size="0.3 0.3 0.3"/></geometry></visual>
  </link>
</robot>)";

CellSettings emptyCell()
{
  CellSettings c;
  c.table = false;
  c.floor = false;
  c.wall = false;
  c.clutter_boxes = 0;
  return c;
}

KinectNoiseSettings noNoise()
{
  KinectNoiseSettings n;
  n.enabled = false;
  return n;
}

/// Noise on, but only the axial part: no lateral jitter, no flying pixels, (almost) no dropouts.
KinectNoiseSettings axialOnly()
{
  KinectNoiseSettings n;
  n.enabled = true;
  n.lateral_sigma_px = 0.0;
  n.flying_pixel_probability = 0.0;
  n.random_dropout = 0.001;
  return n;
}

/// Camera looking along base +z with its optical axis through the wall, `distance` from its front face.
Eigen::Isometry3d cameraFacingWall(double distance)
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.0, 0.0, -kPlaneHalfThicknessM - distance);
  return T;
}

/// URDF-style roll-pitch-yaw (fixed axes, R = Rz(yaw) Ry(pitch) Rx(roll)).
Eigen::Isometry3d pose(const Eigen::Vector3d& xyz, double roll, double pitch, double yaw)
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = xyz;
  return T;
}

/// The cell's typical camera: base_link -> kinect2_link, then the body-to-optical rotation.
Eigen::Isometry3d cellCamera()
{
  return pose(Eigen::Vector3d(1.02, 0.30, 0.36), 0.0, 0.175, M_PI) *
         pose(Eigen::Vector3d::Zero(), -M_PI / 2.0, 0.0, -M_PI / 2.0);
}

std::shared_ptr<RobotModel> sia5() { return RobotModel::fromUrdfFile(VSC_SOURCE_DIR "/urdf/sia5.urdf"); }

JointPositions sia5Joints()
{
  return {{"joint_s", 0.2}, {"joint_l", 0.3}, {"joint_e", 0.0}, {"joint_u", -0.4},
          {"joint_r", 0.1}, {"joint_b", -0.5}, {"joint_t", 0.3}};
}

bool finite(const pcl::PointXYZ& p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z); }
bool allNan(const pcl::PointXYZ& p) { return std::isnan(p.x) && std::isnan(p.y) && std::isnan(p.z); }

bool sameBits(const pcl::PointXYZ& a, const pcl::PointXYZ& b)
{
  return std::memcmp(&a.x, &b.x, sizeof(float)) == 0 && std::memcmp(&a.y, &b.y, sizeof(float)) == 0 &&
         std::memcmp(&a.z, &b.z, sizeof(float)) == 0;
}

struct Stats
{
  std::size_t n = 0;
  double mean = 0.0, sigma = 0.0;
};

Stats stats(const std::vector<double>& values)
{
  Stats s;
  s.n = values.size();
  if (s.n < 2)
    return s;
  for (double v : values)
    s.mean += v;
  s.mean /= static_cast<double>(s.n);
  double ss = 0.0;
  for (double v : values)
    ss += (v - s.mean) * (v - s.mean);
  s.sigma = std::sqrt(ss / static_cast<double>(s.n - 1));
  return s;
}

/// The published fit (Fankhauser et al. 2015), millimetres, written out here from the formula.
double publishedSigmaMm(double z, double theta)
{
  return 1.5 - 0.5 * z + 0.3 * z * z + 0.1 * std::pow(z, 1.5) * theta * theta / std::pow(M_PI / 2.0 - theta, 2.0);
}
}  // namespace

// ---- The noise model ------------------------------------------------------------------------------------

TEST(KinectAxialSigma, MatchesThePublishedFit)
{
  // Head-on: about 1.3 / 1.7 / 2.7 / 4.3 mm at 1 / 2 / 3 / 4 m.
  EXPECT_NEAR(kinectAxialSigma(1.0, 0.0), 1.3e-3, 0.02e-3);
  EXPECT_NEAR(kinectAxialSigma(2.0, 0.0), 1.7e-3, 0.02e-3);
  EXPECT_NEAR(kinectAxialSigma(3.0, 0.0), 2.7e-3, 0.02e-3);
  EXPECT_NEAR(kinectAxialSigma(4.0, 0.0), 4.3e-3, 0.02e-3);
  for (double z : {0.7, 1.5, 2.5, 4.2})
    for (double theta : {0.2, 0.6, 1.0, 1.3})
    {
      SCOPED_TRACE("z " + std::to_string(z) + " theta " + std::to_string(theta));
      EXPECT_NEAR(kinectAxialSigma(z, theta), 1e-3 * publishedSigmaMm(z, theta), 1e-7);
      EXPECT_GT(kinectAxialSigma(z, theta), kinectAxialSigma(z, 0.0));
    }
}

TEST(SimulatorNoise, AxialSigmaAt1mAnd3mMatchesTheModel)
{
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  KinectSimulator sim(*model, emptyCell(), axialOnly());
  const CameraIntrinsics& K = sim.intrinsics();
  for (double distance : {1.0, 3.0})
  {
    SCOPED_TRACE("distance " + std::to_string(distance));
    const SimulatedFrame frame = sim.render({}, cameraFacingWall(distance), 17);
    ASSERT_TRUE(frame.cloud);
    // The central 200 x 200 pixels see the plane within 0.4 rad of head-on.
    std::vector<double> residual;
    std::vector<double> normalized;  // the whole image, each pixel against its own incidence angle
    for (int v = 0; v < K.height; ++v)
      for (int u = 0; u < K.width; ++u)
      {
        const pcl::PointXYZ& p = frame.cloud->at(u, v);
        if (!finite(p))
          continue;
        const double x = (u - K.cx) / K.fx, y = (v - K.cy) / K.fy;
        // No lateral jitter: the point stays on its pixel's ray.
        ASSERT_NEAR(p.x / p.z, x, 1e-5);
        ASSERT_NEAR(p.y / p.z, y, 1e-5);
        const double theta = std::acos(1.0 / std::sqrt(x * x + y * y + 1.0));
        normalized.push_back((p.z - distance) / kinectAxialSigma(distance, theta));
        if (std::abs(u - K.cx) <= 100 && std::abs(v - K.cy) <= 100)
          residual.push_back(p.z - distance);
      }
    const Stats s = stats(residual);
    const double model_sigma = kinectAxialSigma(distance, 0.0);
    ASSERT_GT(s.n, 39000u);
    EXPECT_NEAR(s.sigma, model_sigma, 0.2 * model_sigma);
    EXPECT_LT(std::abs(s.mean), 0.1 * model_sigma);  // no bias
    EXPECT_GT(normalized.size(), static_cast<std::size_t>(0.99 * K.width * K.height));
    EXPECT_NEAR(stats(normalized).sigma, 1.0, 0.1);
  }
}

TEST(SimulatorNoise, LateralJitterMatchesTheSetting)
{
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  KinectNoiseSettings noise = axialOnly();
  noise.lateral_sigma_px = 0.5;
  KinectSimulator sim(*model, emptyCell(), noise);
  const CameraIntrinsics& K = sim.intrinsics();
  const SimulatedFrame frame = sim.render({}, cameraFacingWall(2.0), 5);
  std::vector<double> du, dv;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const pcl::PointXYZ& p = frame.cloud->at(u, v);
      if (!finite(p))
        continue;
      du.push_back(K.fx * p.x / p.z + K.cx - u);
      dv.push_back(K.fy * p.y / p.z + K.cy - v);
    }
  ASSERT_GT(du.size(), 200000u);
  EXPECT_NEAR(stats(du).sigma, 0.5, 0.05);
  EXPECT_NEAR(stats(dv).sigma, 0.5, 0.05);
  EXPECT_LT(std::abs(stats(du).mean), 0.01);
}

TEST(SimulatorNoise, RandomDropoutRate)
{
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  KinectNoiseSettings noise = axialOnly();
  noise.random_dropout = 0.1;
  KinectSimulator sim(*model, emptyCell(), noise);
  const SimulatedFrame frame = sim.render({}, cameraFacingWall(2.0), 8);
  std::size_t missing = 0;
  for (const auto& p : frame.cloud->points)
    missing += !finite(p);
  EXPECT_NEAR(static_cast<double>(missing) / frame.cloud->points.size(), 0.1, 0.01);
}

TEST(SimulatorNoise, GrazingSurfacesDropOut)
{
  // The camera 0.1 m from the plane, its axis 86 degrees from the plane's normal: the central rows of
  // the image see the plane 1-2.3 m away at incidence angles above 1.47 rad.
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(1.5, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.0, 0.0, -kPlaneHalfThicknessM - 0.1);
  KinectNoiseSettings grazing = axialOnly();
  grazing.random_dropout = 0.0;
  KinectNoiseSettings no_grazing = grazing;
  no_grazing.grazing_start_rad = no_grazing.grazing_full_rad = 10.0;
  KinectSimulator with(*model, emptyCell(), grazing), without(*model, emptyCell(), no_grazing);
  const SimulatedFrame a = with.render({}, T, 3), b = without.render({}, T, 3);
  const CameraIntrinsics& K = with.intrinsics();
  int centre = 0, centre_with = 0, centre_without = 0;
  for (int v = static_cast<int>(K.cy) - 10; v <= static_cast<int>(K.cy) + 10; ++v)
    for (int u = static_cast<int>(K.cx) - 20; u <= static_cast<int>(K.cx) + 20; ++u)
    {
      ++centre;
      centre_with += finite(a.cloud->at(u, v));
      centre_without += finite(b.cloud->at(u, v));
    }
  EXPECT_EQ(centre_with, 0);
  EXPECT_GT(centre_without, 0.99 * centre);
}

// ---- Analytic depth without noise -----------------------------------------------------------------------

TEST(Simulator, NoiseFreePlaneMatchesTheAnalyticDepth)
{
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  for (double fraction : {1.0, 0.5})
  {
    const CameraIntrinsics K = CameraIntrinsics().scaled(fraction);
    KinectSimulator sim(*model, emptyCell(), noNoise(), K);
    for (double distance : {0.8, 2.0, 4.0})
    {
      SCOPED_TRACE("fraction " + std::to_string(fraction) + " distance " + std::to_string(distance));
      const SimulatedFrame frame = sim.render({}, cameraFacingWall(distance), 1);
      ASSERT_EQ(static_cast<int>(frame.cloud->width), K.width);
      ASSERT_EQ(static_cast<int>(frame.cloud->height), K.height);
      double worst_z = 0.0, worst_xy = 0.0;
      int valid = 0;
      for (int v = 0; v < K.height; ++v)
        for (int u = 0; u < K.width; ++u)
        {
          const pcl::PointXYZ& p = frame.cloud->at(u, v);
          if (!finite(p))
            continue;
          ++valid;
          worst_z = std::max(worst_z, std::abs(p.z - distance));
          worst_xy = std::max(worst_xy, std::abs(p.x - (u - K.cx) / K.fx * distance));
          worst_xy = std::max(worst_xy, std::abs(p.y - (v - K.cy) / K.fy * distance));
        }
      EXPECT_EQ(valid, K.width * K.height);
      EXPECT_LT(worst_z, kDepthTolM);
      EXPECT_LT(worst_xy, kDepthTolM);
    }
  }
}

TEST(Simulator, NoiseFreeTiltedPlaneMatchesRayPlaneIntersection)
{
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  KinectSimulator sim(*model, emptyCell(), noNoise());
  const CameraIntrinsics& K = sim.intrinsics();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.3, -0.2, -kPlaneHalfThicknessM - 1.6);
  const SimulatedFrame frame = sim.render({}, T, 1);
  int valid = 0;
  double worst = 0.0, min_z = 1e9, max_z = 0.0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const Eigen::Vector3d d((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
      const Eigen::Vector3d d_base = T.linear() * d;
      // The camera-frame depth of the plane z_base = -0.005 along this pixel's ray.
      const double z = (-kPlaneHalfThicknessM - T.translation().z()) / d_base.z();
      const pcl::PointXYZ& p = frame.cloud->at(u, v);
      ASSERT_GT(z, 0.5);
      ASSERT_LT(z, 4.5);
      ASSERT_TRUE(finite(p)) << "pixel " << u << ", " << v << " expected depth " << z;
      ++valid;
      worst = std::max(worst, std::abs(p.z - z));
      min_z = std::min(min_z, z);
      max_z = std::max(max_z, z);
    }
  EXPECT_EQ(valid, K.width * K.height);
  EXPECT_LT(worst, kDepthTolM);
  EXPECT_GT(max_z - min_z, 1.0);
}

// ---- Output format --------------------------------------------------------------------------------------

TEST(Simulator, OrganizedOutputOfTheSensorSize)
{
  const auto model = sia5();
  {
    KinectSimulator sim(*model);
    EXPECT_EQ(sim.intrinsics().width, 512);
    EXPECT_EQ(sim.intrinsics().height, 424);
    const SimulatedFrame frame = sim.render(sia5Joints(), cellCamera(), 1);
    ASSERT_TRUE(frame.cloud);
    EXPECT_EQ(frame.cloud->width, 512u);
    EXPECT_EQ(frame.cloud->height, 424u);
    EXPECT_EQ(frame.cloud->points.size(), 512u * 424u);
    EXPECT_TRUE(frame.cloud->isOrganized());
    EXPECT_FALSE(frame.cloud->is_dense);
    EXPECT_EQ(frame.robot_mask.size(), 512u * 424u);
  }
  {
    const CameraIntrinsics K = CameraIntrinsics().scaled(0.5);
    KinectSimulator sim(*model, CellSettings(), KinectNoiseSettings(), K);
    const SimulatedFrame frame = sim.render(sia5Joints(), cellCamera(), 1);
    EXPECT_EQ(frame.cloud->width, 256u);
    EXPECT_EQ(frame.cloud->height, 212u);
    EXPECT_EQ(frame.cloud->points.size(), 256u * 212u);
    EXPECT_EQ(frame.robot_mask.size(), 256u * 212u);
  }
}

TEST(Simulator, PixelsThatMissEverythingAreNaN)
{
  // A 0.3 m cube 2 m ahead in an empty world: around it the camera looks at empty sky.
  const auto model = RobotModel::fromUrdfString(kCubeUrdf);
  KinectSimulator sim(*model, emptyCell(), KinectNoiseSettings());
  const CameraIntrinsics& K = sim.intrinsics();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.0, 0.0, -2.0);
  const SimulatedFrame frame = sim.render({}, T, 21);
  const double front = 1.85, half = 0.15, margin_px = 2.0;
  int outside = 0, inside = 0, inside_valid = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * K.width + u;
      const pcl::PointXYZ& p = frame.cloud->at(u, v);
      // Pixels from the front face's border (positive inside).
      const double px = (half / front - std::abs(u - K.cx) / K.fx) * K.fx;
      const double py = (half / front - std::abs(v - K.cy) / K.fy) * K.fy;
      if (px < -margin_px || py < -margin_px)
      {
        ++outside;
        EXPECT_TRUE(allNan(p)) << "pixel " << u << ", " << v;
        EXPECT_EQ(frame.robot_mask[k], 0);
      }
      else if (px > margin_px && py > margin_px)
      {
        ++inside;
        if (!finite(p))
          continue;
        ++inside_valid;
        EXPECT_NEAR(p.z, front, 6.0 * kinectAxialSigma(front, 0.3));
        EXPECT_EQ(frame.robot_mask[k], 1);
      }
    }
  EXPECT_GT(outside, 0.9 * K.width * K.height);
  EXPECT_GT(inside, 3000);
  EXPECT_GT(inside_valid, 0.95 * inside);
}

TEST(Simulator, ValidRangeIsEnforced)
{
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  auto count_valid = [&](const KinectNoiseSettings& noise, double distance) {
    KinectSimulator sim(*model, emptyCell(), noise);
    const SimulatedFrame frame = sim.render({}, cameraFacingWall(distance), 2);
    int valid = 0;
    for (const auto& p : frame.cloud->points)
      valid += finite(p);
    return valid;
  };
  const int all = 512 * 424;
  EXPECT_EQ(count_valid(noNoise(), 0.45), 0);
  EXPECT_EQ(count_valid(noNoise(), 0.55), all);
  EXPECT_EQ(count_valid(noNoise(), 4.45), all);
  EXPECT_EQ(count_valid(noNoise(), 4.55), 0);
  KinectNoiseSettings noise = axialOnly();
  noise.random_dropout = 0.0;
  EXPECT_EQ(count_valid(noise, 0.4), 0);
  EXPECT_EQ(count_valid(noise, 0.6), all);
  EXPECT_EQ(count_valid(noise, 4.3), all);
  EXPECT_EQ(count_valid(noise, 4.7), 0);
  KinectNoiseSettings narrow = noNoise();
  narrow.min_range_m = 1.0;
  narrow.max_range_m = 2.0;
  EXPECT_EQ(count_valid(narrow, 0.9), 0);
  EXPECT_EQ(count_valid(narrow, 1.5), all);
  EXPECT_EQ(count_valid(narrow, 2.1), 0);
}

TEST(Simulator, ValidRangeCutsATiltedPlane)
{
  // The camera 0.4 m from the plane, looking 60 degrees away from its normal: depths from 0.4 m to far away.
  const auto model = RobotModel::fromUrdfString(kWallUrdf);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI / 3.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.0, 0.0, -kPlaneHalfThicknessM - 0.4);
  KinectNoiseSettings unlimited = noNoise();
  unlimited.min_range_m = 0.0;
  unlimited.max_range_m = 1000.0;
  KinectSimulator reference(*model, emptyCell(), unlimited), limited(*model, emptyCell(), noNoise());
  KinectNoiseSettings noise = axialOnly();
  noise.random_dropout = 0.0;
  noise.grazing_start_rad = noise.grazing_full_rad = 10.0;
  KinectSimulator noisy(*model, emptyCell(), noise);
  const SimulatedFrame ref = reference.render({}, T, 4), lim = limited.render({}, T, 4), noi = noisy.render({}, T, 4);
  int near = 0, far = 0, in_range = 0, noisy_valid = 0;
  for (std::size_t k = 0; k < ref.cloud->points.size(); ++k)
  {
    const pcl::PointXYZ &r = ref.cloud->points[k], &l = lim.cloud->points[k], &n = noi.cloud->points[k];
    if (finite(n))
    {
      ++noisy_valid;
      EXPECT_GE(n.z, 0.5);
      EXPECT_LE(n.z, 4.5);
    }
    if (!finite(r))
    {
      EXPECT_FALSE(finite(l));
      continue;
    }
    if (r.z < 0.5)
    {
      ++near;
      EXPECT_TRUE(allNan(l));
    }
    else if (r.z > 4.5)
    {
      ++far;
      EXPECT_TRUE(allNan(l));
    }
    else
    {
      ++in_range;
      ASSERT_TRUE(finite(l));
      EXPECT_EQ(l.z, r.z);
    }
  }
  EXPECT_GT(near, 1000);  // the scene does reach both limits
  EXPECT_GT(far, 1000);
  EXPECT_GT(in_range, 50000);
  EXPECT_GT(noisy_valid, 0.8 * in_range);
}

// ---- The ground-truth robot mask ------------------------------------------------------------------------

TEST(Simulator, RobotMaskMarksThePixelsOfTheRobot)
{
  const auto model = sia5();
  const JointPositions joints = sia5Joints();
  const Eigen::Isometry3d T = cellCamera();
  // Noise-free: a pixel shows the robot exactly when the robot rendered alone gives the same depth there.
  KinectSimulator cell(*model, CellSettings(), noNoise()), robot_only(*model, emptyCell(), noNoise());
  const SimulatedFrame a = cell.render(joints, T, 1), b = robot_only.render(joints, T, 1);
  int robot = 0, environment = 0, mismatches = 0;
  for (std::size_t k = 0; k < a.cloud->points.size(); ++k)
  {
    const pcl::PointXYZ &p = a.cloud->points[k], &q = b.cloud->points[k];
    const bool is_robot = finite(p) && finite(q) && p.z == q.z;
    mismatches += (a.robot_mask[k] == 1) != is_robot;
    EXPECT_LE(a.robot_mask[k], 1);
    robot += is_robot;
    environment += finite(p) && !is_robot;
    // Alone, every robot return is in the mask.
    EXPECT_EQ(b.robot_mask[k], finite(q) ? 1 : 0);
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_GT(robot, 2000);
  EXPECT_GT(environment, 20000);

  // With noise: mask pixels are valid returns near the robot's depth, and most robot pixels are marked.
  KinectSimulator noisy(*model, CellSettings(), KinectNoiseSettings());
  const SimulatedFrame c = noisy.render(joints, T, 9);
  int marked = 0;
  for (std::size_t k = 0; k < c.cloud->points.size(); ++k)
  {
    if (!c.robot_mask[k])
      continue;
    ++marked;
    const pcl::PointXYZ &p = c.cloud->points[k], &q = b.cloud->points[k];
    ASSERT_TRUE(finite(p));
    ASSERT_TRUE(finite(q));
    EXPECT_NEAR(p.z, q.z, 0.15);
  }
  EXPECT_GT(marked, 0.85 * robot);
  EXPECT_LE(marked, robot);
}

// ---- Determinism ----------------------------------------------------------------------------------------

TEST(Simulator, DeterministicForASeedDifferentForAnother)
{
  const auto model = sia5();
  const JointPositions joints = sia5Joints();
  const Eigen::Isometry3d T = cellCamera();
  KinectSimulator sim(*model), other_instance(*model);
  const SimulatedFrame first = sim.render(joints, T, 11);
  const SimulatedFrame different = sim.render(joints, T, 12);
  const SimulatedFrame again = sim.render(joints, T, 11);
  const SimulatedFrame fresh = other_instance.render(joints, T, 11);
  const std::size_t n = first.cloud->points.size();
  ASSERT_EQ(again.cloud->points.size(), n);
  ASSERT_EQ(fresh.cloud->points.size(), n);
  ASSERT_EQ(different.cloud->points.size(), n);
  std::size_t valid = 0, differ = 0;
  for (std::size_t k = 0; k < n; ++k)
  {
    ASSERT_TRUE(sameBits(first.cloud->points[k], again.cloud->points[k])) << "pixel " << k;
    ASSERT_TRUE(sameBits(first.cloud->points[k], fresh.cloud->points[k])) << "pixel " << k;
    ASSERT_EQ(first.robot_mask[k], again.robot_mask[k]);
    ASSERT_EQ(first.robot_mask[k], fresh.robot_mask[k]);
    if (finite(first.cloud->points[k]))
    {
      ++valid;
      differ += !sameBits(first.cloud->points[k], different.cloud->points[k]);
    }
  }
  ASSERT_GT(valid, n / 2);
  EXPECT_GT(differ, 0.95 * valid);
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
