// Tests of the realistic world and its ray caster: the ray caster against the virtual sensor's z-buffer
// raster on a noise-free scene, the world robot's detail and its bounded, crack-free surface offset,
// flying pixels at depth edges (and none on flat interiors), the depth offset and the true intrinsics
// in the output, the encoder offsets, and determinism for a seed.
#include "virtual_sensor_calibration/sim/realistic_world.h"

#include "../src/core/pipeline.h"
#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/camera_info.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <random>
#include <vector>

using namespace virtual_sensor_calibration;
using namespace virtual_sensor_calibration::sim;

namespace
{
std::shared_ptr<const RobotModel> sia5()
{
  static const std::shared_ptr<const RobotModel> model = RobotModel::fromUrdfFile(VSC_SOURCE_DIR "/urdf/sia5.urdf");
  return model;
}

/// One world for the tests that need its defaults (building it takes a fraction of a second).
const RealisticWorld& defaultWorld()
{
  static const RealisticWorld world(sia5(), RealisticWorldSettings{}, 11);
  return world;
}

JointPositions armPose()
{
  return {{"joint_s", 0.4}, {"joint_l", 0.3}, {"joint_e", -0.2}, {"joint_u", 0.5},
          {"joint_r", 0.3}, {"joint_b", -0.6}, {"joint_t", 0.2}};
}

const Eigen::Isometry3d kCamera = lookAtOptical({1.5, 0.5, 0.7}, {0.15, 0.0, 0.35});

/// Guesses as the bench's levels make them: the camera centre moved by exactly `distance_m` in a random direction,
/// the camera turned by exactly `angle_rad` about a random axis through its centre.
class LevelGuesses
{
public:
  explicit LevelGuesses(unsigned seed) : rng_(seed) {}
  Eigen::Isometry3d next(const Eigen::Isometry3d& camera, double distance_m, double angle_rad)
  {
    Eigen::Isometry3d guess = camera;
    guess.translation() += distance_m * randomUnit();
    guess.linear() = Eigen::AngleAxisd(angle_rad, randomUnit()).toRotationMatrix() * camera.linear();
    return guess;
  }

private:
  Eigen::Vector3d randomUnit() { return Eigen::Vector3d(normal_(rng_), normal_(rng_), normal_(rng_)).normalized(); }
  std::mt19937 rng_;
  std::normal_distribution<double> normal_;
};


/// Pixels whose exact depth has a step above `step_m` to a neighbour within `radius` pixels.
std::vector<bool> nearStep(const RealisticFrame& f, int W, int H, int radius, double step_m)
{
  std::vector<bool> out(f.exact_depth_m.size(), false);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const float z = f.exact_depth_m[static_cast<std::size_t>(v) * W + u];
      if (!std::isfinite(z))
        continue;
      for (int dv = -radius; dv <= radius; ++dv)
        for (int du = -radius; du <= radius; ++du)
        {
          const int uu = u + du, vv = v + dv;
          if (uu < 0 || vv < 0 || uu >= W || vv >= H)
            continue;
          const float zn = f.exact_depth_m[static_cast<std::size_t>(vv) * W + uu];
          if (std::isfinite(zn) && std::abs(zn - z) > step_m)
            out[static_cast<std::size_t>(v) * W + u] = true;
        }
    }
  return out;
}
}  // namespace

TEST(RayCaster, AgreesWithTheZBufferRasterOnANoiseFreeScene)
{
  const auto model = sia5();
  const PosedRobot posed = model->forwardKinematics(armPose());
  TriangleMesh table = makeBox({1.12, 0.68, 0.51});
  const Eigen::Isometry3f T_base_table(Eigen::Translation3f(0.25f, 0.0f, -0.255f));

  TriangleScene raster_scene;
  raster_scene.addRobot(*model, posed);
  raster_scene.add(table, T_base_table, -1);
  RayScene ray_scene;
  for (std::size_t g = 0; g < model->geometry().size(); ++g)
    ray_scene.add(std::make_shared<const MeshBvh>(model->geometry()[g].mesh), posed.T_base_geometry[g], 0);
  ray_scene.add(std::make_shared<const MeshBvh>(table), T_base_table, -1);

  const CameraIntrinsics K;
  DepthImage raster;
  renderDepth(raster_scene, K, kCamera, true, raster);
  RayCastImage cast;
  rayCastDepth(ray_scene, K, kCamera, true, cast);

  int both = 0, close = 0, only_one = 0, robot = 0, silhouette = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * K.width + u;
      const bool a = raster.triangle[k] >= 0, b = cast.instance[k] >= 0;
      if (a && raster_scene.tag[static_cast<std::size_t>(raster.triangle[k])] >= 0)
        ++robot;
      if (a != b)
        ++only_one;
      if (u + 1 < K.width && (raster.triangle[k] >= 0) != (raster.triangle[k + 1] >= 0))
        ++silhouette;
      if (a && b)
      {
        ++both;
        close += std::abs(raster.depth_m[k] - cast.depth_m[k]) < 1e-4f ? 1 : 0;
      }
    }
  ASSERT_GT(robot, 5000) << "the robot should fill a good part of the image";
  ASSERT_GT(silhouette, 100);
  // Hits differ only on pixels whose centre lies on a silhouette edge; a shift of a fraction of a pixel in
  // either renderer moves whole silhouettes and fails this.
  EXPECT_LT(only_one, silhouette / 20) << "pixels hit by one renderer only, of " << silhouette << " silhouette pixels";
  // Depths differ only where the two pick different triangles at a depth step.
  EXPECT_GT(close, both - std::max(20, both / 500)) << close << " of " << both << " within 0.1 mm";
}

TEST(RayCaster, ExactDepthOfAPlaneAndBackFaceCulling)
{
  TriangleMesh box = makeBox({4.0, 4.0, 0.2});  // front face at z = -0.1 of its frame, facing -z
  RayScene scene;
  scene.add(std::make_shared<const MeshBvh>(box), Eigen::Isometry3f(Eigen::Translation3f(0.0f, 0.0f, 2.1f)), 3);
  CameraIntrinsics K;
  RayCastImage img;
  rayCastDepth(scene, K, Eigen::Isometry3d::Identity(), true, img);
  for (std::size_t k = 0; k < img.depth_m.size(); k += 97)
  {
    ASSERT_GE(img.instance[k], 0);
    EXPECT_NEAR(img.depth_m[k], 2.0, 1e-5);
  }
  EXPECT_EQ(scene.tag(0), 3);
  // From inside the box, only back faces are in front of the camera: culled, nothing is hit.
  rayCastDepth(scene, K, Eigen::Isometry3d(Eigen::Translation3d(0.0, 0.0, 2.1)), true, img);
  EXPECT_TRUE(std::all_of(img.instance.begin(), img.instance.end(), [](int i) { return i < 0; }));
  rayCastDepth(scene, K, Eigen::Isometry3d(Eigen::Translation3d(0.0, 0.0, 2.1)), false, img);
  EXPECT_NEAR(img.depth_m[static_cast<std::size_t>(212) * 512 + 256], 0.1, 1e-5);
}

TEST(RealisticWorld, RobotIsDetailedCrackFreeAndOffsetWithinTheSetting)
{
  const RealisticWorld& world = defaultWorld();
  const double bound_m = world.settings().surface_offset_max_m;
  EXPECT_GE(world.robotTriangleCount(), 100000u);
  EXPECT_LT(world.robotTriangleCount(), 400000u);

  const auto& model_geometry = sia5()->geometry();
  ASSERT_EQ(world.robotGeometry().size(), model_geometry.size());
  double max_offset = 0.0, sum_offset = 0.0;
  int samples = 0;
  for (std::size_t g = 0; g < model_geometry.size(); ++g)
  {
    const TriangleMesh& w = world.robotGeometry()[g].mesh;
    const TriangleMesh& m = model_geometry[g].mesh;
    // Watertight by position: every edge is shared by exactly two triangles (a crack leaves edges used once).
    std::map<std::pair<std::array<float, 3>, std::array<float, 3>>, int> edges;
    for (const auto& t : w.triangles)
      for (int c = 0; c < 3; ++c)
      {
        const Eigen::Vector3f& p = w.vertices[t[c]];
        const Eigen::Vector3f& q = w.vertices[t[(c + 1) % 3]];
        std::array<float, 3> a{p.x(), p.y(), p.z()}, b{q.x(), q.y(), q.z()};
        if (b < a)
          std::swap(a, b);
        ++edges[{a, b}];
      }
    int open = 0;
    for (const auto& e : edges)
      open += e.second != 2 ? 1 : 0;
    EXPECT_EQ(open, 0) << "link geometry " << g << " has edges not shared by two triangles";

    for (std::size_t i = 0; i < w.vertices.size(); i += 23)
    {
      double d = std::numeric_limits<double>::max();
      for (const auto& t : m.triangles)
        d = std::min(d, pointTriangleDistance(w.vertices[i].cast<double>(), m.vertices[t[0]].cast<double>(),
                                              m.vertices[t[1]].cast<double>(), m.vertices[t[2]].cast<double>()));
      max_offset = std::max(max_offset, d);
      sum_offset += d;
      ++samples;
    }
  }
  EXPECT_LE(max_offset, bound_m + 1e-5);
  EXPECT_GT(max_offset, 0.7 * bound_m) << "the offset should reach near its bound somewhere";
  EXPECT_GT(sum_offset / samples, 0.2 * bound_m) << "the surface should be offset, not only here and there";
}

TEST(RealisticWorld, FlyingPixelsAtDepthEdgesAndNoneOnFlatInteriors)
{
  const RealisticWorld& world = defaultWorld();
  const RealisticScene scene = world.drawScene(3);
  const RealisticFrame f = world.render(scene, armPose(), kCamera, 5);
  const int W = scene.intrinsics.width, H = scene.intrinsics.height;
  const std::vector<bool> edge = nearStep(f, W, H, 1, 0.10), near_any = nearStep(f, W, H, 3, 0.01);
  int edge_n = 0, edge_mixed = 0, flat_n = 0, flat_mixed = 0;
  for (std::size_t k = 0; k < f.exact_depth_m.size(); ++k)
  {
    const auto& p = f.cloud->points[k];
    if (!std::isfinite(p.z))
      continue;
    const bool mixed = std::abs(p.z - f.exact_depth_m[k]) > 0.02;
    if (edge[k])
    {
      ++edge_n;
      edge_mixed += mixed ? 1 : 0;
    }
    else if (!near_any[k] && f.part[k] == static_cast<std::uint8_t>(WorldPart::Environment) && p.z < 2.0f)
    {
      ++flat_n;
      flat_mixed += mixed ? 1 : 0;
    }
  }
  ASSERT_GT(edge_n, 500);
  ASSERT_GT(flat_n, 5000);
  EXPECT_GT(static_cast<double>(edge_mixed) / edge_n, 0.5) << edge_mixed << " of " << edge_n << " edge pixels";
  EXPECT_LT(static_cast<double>(flat_mixed) / flat_n, 0.002) << flat_mixed << " of " << flat_n << " flat pixels";
  // The flags agree: no flying pixel away from a depth step.
  const std::vector<bool> step = nearStep(f, W, H, 2, world.settings().sensor.flying_edge_m);
  for (std::size_t k = 0; k < f.flying.size(); ++k)
    ASSERT_TRUE(!f.flying[k] || step[k]) << "pixel " << k;
}

TEST(RealisticWorld, DepthOffsetIntrinsicsAndEncoderOffsetsAreInTheOutput)
{
  const RealisticWorld& world = defaultWorld();
  const RealisticWorldSettings& s = world.settings();
  for (unsigned seed : {1u, 2u, 3u})
  {
    RealisticScene scene = world.drawScene(seed);
    EXPECT_GE(std::abs(scene.depth_offset_m), s.sensor.depth_offset_min_m);
    EXPECT_LE(std::abs(scene.depth_offset_m), s.sensor.depth_offset_max_m);
    const CameraIntrinsics nominal;
    EXPECT_LE(std::abs(scene.intrinsics.fx / nominal.fx - 1.0), s.focal_error_max);
    EXPECT_LE(std::abs(scene.intrinsics.cy - nominal.cy), s.principal_point_error_max_px);
    EXPECT_GT(std::abs(scene.intrinsics.fx - nominal.fx) + std::abs(scene.intrinsics.cx - nominal.cx), 1e-3);
    for (const auto& j : scene.joint_offsets_rad)
    {
      EXPECT_GE(std::abs(j.second), s.joint_offset_min_rad - 1e-12) << j.first;
      EXPECT_LE(std::abs(j.second), s.joint_offset_max_rad + 1e-12) << j.first;
    }
    if (seed == 1)
      scene.depth_offset_m = 0.003;
    const RealisticFrame f = world.render(scene, armPose(), kCamera, 7);
    for (const auto& j : armPose())
      EXPECT_DOUBLE_EQ(f.world_joints.at(j.first), j.second + scene.joint_offsets_rad.at(j.first));

    // The offset: the median depth change over flat interior pixels, where only noise adds to it.
    const int W = scene.intrinsics.width, H = scene.intrinsics.height;
    const std::vector<bool> near_any = nearStep(f, W, H, 3, 0.01);
    std::vector<double> change;
    for (std::size_t k = 0; k < f.exact_depth_m.size(); ++k)
      if (std::isfinite(f.cloud->points[k].z) && !near_any[k] && !f.flying[k])
        change.push_back(f.cloud->points[k].z - f.exact_depth_m[k]);
    ASSERT_GT(change.size(), 20000u);
    std::nth_element(change.begin(), change.begin() + change.size() / 2, change.end());
    EXPECT_NEAR(change[change.size() / 2], scene.depth_offset_m, 0.0004) << "seed " << seed;

    // The cloud follows the true pinhole exactly: the fit finds the true intrinsics, not the nominal ones.
    const IntrinsicsFit fit = fitIntrinsicsFromCloud(*f.cloud);
    ASSERT_TRUE(fit.ok) << fit.reason;
    EXPECT_NEAR(fit.intrinsics.fx, scene.intrinsics.fx, 0.01);
    EXPECT_NEAR(fit.intrinsics.fy, scene.intrinsics.fy, 0.01);
    EXPECT_NEAR(fit.intrinsics.cx, scene.intrinsics.cx, 0.01);
    EXPECT_NEAR(fit.intrinsics.cy, scene.intrinsics.cy, 0.01);
  }
}

TEST(RealisticWorld, GeometryTheModelLacksIsSeen)
{
  const RealisticWorld& world = defaultWorld();
  const RealisticScene scene = world.drawScene(4);
  const RealisticFrame f = world.render(scene, armPose(), kCamera, 1);
  std::map<WorldPart, int> count;
  for (auto p : f.part)
    ++count[static_cast<WorldPart>(p)];
  EXPECT_GT(count[WorldPart::Robot], 5000);
  EXPECT_GT(count[WorldPart::Cable], 100);
  EXPECT_GT(count[WorldPart::Tool], 100);
  EXPECT_GT(count[WorldPart::Environment], 50000);
  int mask = 0;
  for (std::size_t k = 0; k < f.robot_mask.size(); ++k)
    if (f.robot_mask[k])
    {
      ++mask;
      ASSERT_EQ(f.part[k], static_cast<std::uint8_t>(WorldPart::Robot));
      ASSERT_FALSE(f.flying[k]);
    }
  EXPECT_GT(mask, count[WorldPart::Robot] / 2);
}

TEST(RealisticWorld, DeterministicForASeed)
{
  const RealisticWorld& world = defaultWorld();
  const RealisticWorld again(sia5(), RealisticWorldSettings{}, 11);
  ASSERT_EQ(again.robotTriangleCount(), world.robotTriangleCount());
  EXPECT_EQ(again.robotGeometry()[3].mesh.vertices[100], world.robotGeometry()[3].mesh.vertices[100]);

  const RealisticScene scene = world.drawScene(9), scene_again = again.drawScene(9);
  EXPECT_EQ(scene.depth_offset_m, scene_again.depth_offset_m);
  const RealisticFrame a = world.render(scene, armPose(), kCamera, 21);
  const RealisticFrame b = again.render(scene_again, armPose(), kCamera, 21);
  const RealisticFrame c = world.render(scene, armPose(), kCamera, 22);
  const std::size_t bytes = a.cloud->points.size() * sizeof(pcl::PointXYZ);
  ASSERT_EQ(b.cloud->points.size(), a.cloud->points.size());
  EXPECT_EQ(std::memcmp(a.cloud->points.data(), b.cloud->points.data(), bytes), 0);
  EXPECT_NE(std::memcmp(a.cloud->points.data(), c.cloud->points.data(), bytes), 0);
  EXPECT_EQ(a.robot_mask, b.robot_mask);
}

// From 25 cm and 25 deg off, in a world with flying pixels at every edge, a second robot, a cable, a tool and
// boxes touching the base: the robot's templates slid over the depth image put the camera near the truth, and the
// calibration ends at the world's systematic error (its encoder offsets, surface and depth offset), not in the
// clutter.
TEST(RealisticWorld, TemplatesFindTheRobotFromTwentyFiveCentimetresAmidClutter)
{
  const RealisticWorld& world = defaultWorld();
  const RealisticScene scene = world.drawScene(5);
  const RealisticFrame f = world.render(scene, armPose(), kCamera, 3);
  const IntrinsicsFit fit = fitIntrinsicsFromCloud(*f.cloud);
  ASSERT_TRUE(fit.ok) << fit.reason;
  const std::vector<CalibrationFrame> frames{{f.cloud, armPose()}};
  const std::vector<PosedRobot> posed{sia5()->forwardKinematics(armPose())};
  Calibrator calibrator(sia5(), CalibrationSettings(), fit.intrinsics);
  const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> offsets = {
      {{1, -1, 0.5}, {0.2, 1, 0.3}}, {{-0.3, 0.8, -1}, {1, 0, -0.4}}, {{0.5, 0.5, 1}, {-0.6, 0.4, 1}},
      {{0, 1, 0}, {0, 0, 1}}};
  for (const auto& o : offsets)
  {
    Eigen::Isometry3d guess = kCamera;
    guess.translation() += 0.25 * o.first.normalized();
    guess.linear() = Eigen::AngleAxisd(25.0 * kDegToRad, o.second.normalized()).toRotationMatrix() * kCamera.linear();
    const std::vector<Eigen::Isometry3d> hypotheses =
        templateHypotheses(*sia5(), posed, frames, fit.intrinsics, guess, 6);
    ASSERT_FALSE(hypotheses.empty());
    double nearest_deg = 1e9, nearest_mm = 1e9;
    for (const auto& T : hypotheses)
    {
      const Eigen::Isometry3d d = kCamera.inverse() * T;
      if (Eigen::AngleAxisd(d.linear()).angle() * kRadToDeg < nearest_deg)
      {
        nearest_deg = Eigen::AngleAxisd(d.linear()).angle() * kRadToDeg;
        nearest_mm = d.translation().norm() * 1e3;
      }
    }
    const CalibrationResult r = calibrator.calibrate(frames, guess);
    const Eigen::Isometry3d d = kCamera.inverse() * r.T_base_camera;
    const double error_mm = d.translation().norm() * 1e3, error_deg = Eigen::AngleAxisd(d.linear()).angle() * kRadToDeg;
    std::printf("guess %.0f mm / %.0f deg: nearest template hypothesis %.1f mm / %.2f deg; result %.2f mm / %.3f deg\n",
                (guess.translation() - kCamera.translation()).norm() * 1e3, 25.0, nearest_mm, nearest_deg, error_mm,
                error_deg);
    EXPECT_LT(nearest_deg, 15.0);
    EXPECT_LT(error_mm, 20.0);
    EXPECT_LT(error_deg, 1.0);
  }
}

// The robot well off the axis of a camera, and a guess turned 25 deg further that way, which puts the robot 40 deg
// off the guess's axis and out of its view: the templates are seen with the robot on the axis, so their image is not
// stretched as it is out there, and the best of them places the robot within a few centimetres of where it is.
TEST(RealisticWorld, TemplatesFindARobotThatTheGuessPutsFarOffItsAxis)
{
  const RealisticWorld& world = defaultWorld();
  const RealisticScene scene = world.drawScene(5);
  Eigen::Isometry3d camera = kCamera;
  camera.linear() = camera.linear() * Eigen::AngleAxisd(15.0 * kDegToRad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const RealisticFrame f = world.render(scene, armPose(), camera, 3);
  const IntrinsicsFit fit = fitIntrinsicsFromCloud(*f.cloud);
  ASSERT_TRUE(fit.ok) << fit.reason;
  const std::vector<CalibrationFrame> frames{{f.cloud, armPose()}};
  const std::vector<PosedRobot> posed{sia5()->forwardKinematics(armPose())};
  const Eigen::Vector3d centre_base = posed[0].bounds_base.center();
  const Eigen::Vector3d centre_true = camera.inverse() * centre_base;
  Calibrator calibrator(sia5(), CalibrationSettings(), fit.intrinsics);
  for (const Eigen::Vector3d& shift : {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0.5), Eigen::Vector3d(-0.5, -1, 1)})
  {
    Eigen::Isometry3d guess = camera;
    guess.translation() += 0.25 * (camera.linear() * shift.normalized());
    guess.linear() = camera.linear() * Eigen::AngleAxisd(25.0 * kDegToRad, Eigen::Vector3d::UnitY()).toRotationMatrix();
    const Eigen::Vector3d centre_guess = guess.inverse() * centre_base;
    const double off_axis_deg = std::acos(centre_guess.normalized().z()) * kRadToDeg;
    const std::vector<Eigen::Isometry3d> hypotheses =
        templateHypotheses(*sia5(), posed, frames, fit.intrinsics, guess, 6);
    ASSERT_FALSE(hypotheses.empty());
    double nearest_mm = 1e9, nearest_deg = 0.0;
    for (const auto& T : hypotheses)
    {
      const double mm = (T.inverse() * centre_base - centre_true).norm() * 1e3;
      if (mm < nearest_mm)
      {
        nearest_mm = mm;
        nearest_deg = Eigen::AngleAxisd((camera.inverse() * T).linear()).angle() * kRadToDeg;
      }
    }
    const CalibrationResult r = calibrator.calibrate(frames, guess);
    const double result_mm = (r.T_base_camera.inverse() * centre_base - centre_true).norm() * 1e3;
    std::printf("robot %.0f deg off the guess's axis: the nearest hypothesis puts it %.0f mm off (camera %.1f deg off), "
                "the result %.1f mm\n",
                off_axis_deg, nearest_mm, nearest_deg, result_mm);
    EXPECT_GT(off_axis_deg, 30.0);
    EXPECT_LT(nearest_mm, 100.0);  // 51-62 mm; 259-564 mm with the templates seen from the guess itself
    EXPECT_LT(result_mm, 20.0);
  }
}

// A twin of the robot in view, in the same pose, on a pedestal 1 m to its side: from guesses 25 cm / 25 deg off, where
// the first solve fails and the start hypotheses run, the search ends at the robot near the guess, not at the twin
// (which fits as well, but is 1 m and more away from every guess). Ending at the first good solution wherever it is,
// 3 of these 12 ended on the twin.
TEST(RealisticWorld, AnIdenticalRobotBesideItDoesNotEndTheSearchFarFromTheGuess)
{
  const RealisticWorld& world = defaultWorld();
  RealisticScene scene = world.drawScene(7);
  scene.T_base_second_robot = Eigen::Isometry3d(Eigen::Translation3d(0.0, 1.0, 0.0));
  scene.second_robot_joints = armPose();
  // The twin on a pedestal level with the table's top, as the world puts its second robot (the pedestal drawn for
  // that one stays, empty, as clutter, with the boxes at the base).
  const double table_h = world.settings().cell.table_size_m.z();
  Eigen::Isometry3f T_pedestal = Eigen::Isometry3f::Identity();
  T_pedestal.translation() = Eigen::Vector3f(0.0f, 1.0f, static_cast<float>(-0.5 * table_h));
  scene.extra_environment.append(makeBox({0.4, 0.4, table_h}), T_pedestal);
  const Eigen::Isometry3d camera = lookAtOptical({2.4, 0.5, 1.0}, {0.1, 0.5, 0.4});
  const RealisticFrame f = world.render(scene, armPose(), camera, 3);
  const IntrinsicsFit fit = fitIntrinsicsFromCloud(*f.cloud);
  ASSERT_TRUE(fit.ok) << fit.reason;
  const std::vector<CalibrationFrame> frames{{f.cloud, armPose()}};
  const Eigen::Vector3d centre_base = sia5()->forwardKinematics(armPose()).bounds_base.center();
  const Eigen::Vector3d centre_true = camera.inverse() * centre_base;
  // Both robots are in the camera's view.
  for (const Eigen::Vector3d& c : {centre_base, Eigen::Vector3d(scene.T_base_second_robot * centre_base)})
  {
    const Eigen::Vector3d p = camera.inverse() * c;
    int u = 0, v = 0;
    EXPECT_TRUE(p.z() > 0 && fit.intrinsics.pixelOf(p.x(), p.y(), p.z(), u, v)) << c.transpose();
  }
  Calibrator calibrator(sia5(), CalibrationSettings(), fit.intrinsics);
  LevelGuesses guesses(5);
  int hypotheses_ran = 0;
  for (int trial = 0; trial < 12; ++trial)
  {
    const CalibrationResult r = calibrator.calibrate(frames, guesses.next(camera, 0.25, 25.0 * kDegToRad));
    const double result_mm = (r.T_base_camera.inverse() * centre_base - centre_true).norm() * 1e3;
    std::printf("guess %d: %d hypotheses, the robot %.1f mm off at the result\n", trial, r.hypotheses, result_mm);
    hypotheses_ran += r.hypotheses > 0;
    EXPECT_LT(result_mm, 50.0) << "trial " << trial;
  }
  EXPECT_GT(hypotheses_ran, 0) << "the start hypotheses must run for the test to mean anything";
}

// A post the model lacks stands between the camera and the robot and hides part of it. From guesses 3 cm / 3 deg off,
// the result stays at the robot, whether or not the gate then trusts it: when no start passes the gate, the one
// nearest the guess is reported, not a better-scoring fit of the post and the wall elsewhere.
TEST(RealisticWorld, AnOccludedRobotIsReportedWhereItIsNotFarAway)
{
  const RealisticWorld& world = defaultWorld();
  RealisticScene scene = world.drawScene(9);
  const Eigen::Isometry3d camera = kCamera;
  const Eigen::Vector3d centre_base = sia5()->forwardKinematics(armPose()).bounds_base.center();
  const Eigen::Vector3d eye = camera.translation();
  const Eigen::Vector3d at = eye + 0.7 * (centre_base - eye);
  Eigen::Isometry3f T_post = Eigen::Isometry3f::Identity();
  T_post.translation() = at.cast<float>();
  T_post.linear() =
      Eigen::AngleAxisf(static_cast<float>(std::atan2(eye.y() - at.y(), eye.x() - at.x())), Eigen::Vector3f::UnitZ())
          .toRotationMatrix();
  scene.extra_environment.append(makeBox({0.02, 0.05, 1.2}), T_post);
  const RealisticFrame f = world.render(scene, armPose(), camera, 4);
  const IntrinsicsFit fit = fitIntrinsicsFromCloud(*f.cloud);
  ASSERT_TRUE(fit.ok) << fit.reason;
  const std::vector<CalibrationFrame> frames{{f.cloud, armPose()}};
  const Eigen::Vector3d centre_true = camera.inverse() * centre_base;
  Calibrator calibrator(sia5(), CalibrationSettings(), fit.intrinsics);
  LevelGuesses guesses(3);
  for (int trial = 0; trial < 6; ++trial)
  {
    const CalibrationResult r = calibrator.calibrate(frames, guesses.next(camera, 0.03, 3.0 * kDegToRad));
    const double result_mm = (r.T_base_camera.inverse() * centre_base - centre_true).norm() * 1e3;
    std::printf("guess %d: %s, %d hypotheses, the robot %.1f mm off at the result\n", trial,
                r.converged ? "converged" : r.reason.substr(0, 60).c_str(), r.hypotheses, result_mm);
    EXPECT_LT(result_mm, 30.0) << "trial " << trial;
  }
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
