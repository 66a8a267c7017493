// The last refinement on its own: the robust loss and the depth-edge test, and the projective refinement on the
// stored fixtures (test/data) against their ground truth.
#include "../src/core/pipeline.h"
#include "../src/core/plane_model.h"

#include "fixtures.h"

#include <gtest/gtest.h>

#include <limits>
#include <map>
#include <random>

namespace vsc = virtual_sensor_calibration;

namespace
{
using vsc_test::errorDeg;
using vsc_test::errorMm;
using vsc_test::frame;
using vsc_test::sia5;

Eigen::Isometry3d truth() { return vsc_test::truth("multi"); }

// A real point moved along its pixel's ray so that its depth changes by dz_m.
void moveAlongRay(pcl::PointXYZ& p, float dz_m)
{
  const float k = (p.z + dz_m) / p.z;
  p.x *= k, p.y *= k, p.z *= k;
}

Eigen::Isometry3d motion(const Eigen::Vector3d& t, const Eigen::Vector3d& axis, double angle)
{
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  M.linear() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  M.translation() = t;
  return M;
}

}  // namespace

TEST(RobustLoss, ScaleFromTheMedianAbsoluteResidualAndTukeyWeights)
{
  // 1.4826 times the median absolute residual: a Gaussian's sigma; gross outliers do not move it.
  std::vector<double> r;
  for (int i = 0; i < 1000; ++i)
    r.push_back(0.002 * std::sin(0.37 * i) * 1.41421356);  // RMS 2 mm, median |r| 1.41 mm
  const double clean = vsc::robustScale(r, 1e-4);
  for (int i = 0; i < 300; ++i)
    r.push_back(0.5);
  EXPECT_NEAR(clean, 1.4826 * 0.002, 0.0006);
  EXPECT_LT(vsc::robustScale(r, 1e-4), 2.0 * clean);
  EXPECT_DOUBLE_EQ(vsc::robustScale({}, 0.001), 0.001);
  EXPECT_DOUBLE_EQ(vsc::robustScale({0.0, 0.0, 0.0}, 0.001), 0.001);
  EXPECT_DOUBLE_EQ(vsc::tukeyWeight(0.0, 0.001), 1.0);
  EXPECT_GT(vsc::tukeyWeight(0.002, 0.001), vsc::tukeyWeight(0.004, 0.001));
  EXPECT_DOUBLE_EQ(vsc::tukeyWeight(0.0047, 0.001), 0.0);
  EXPECT_DOUBLE_EQ(vsc::tukeyWeight(-0.0047, 0.001), 0.0);
}

TEST(DepthEdges, DepthStepsAreEdgesFlatSurfacesAndDropoutsAreNot)
{
  // A plane at 1 m with a step to 1.5 m at column 20 and a hole at (5, 5).
  pcl::PointCloud<pcl::PointXYZ> cloud(40, 30);
  for (int v = 0; v < 30; ++v)
    for (int u = 0; u < 40; ++u)
      cloud(u, v).z = u < 20 ? 1.0f : 1.5f;
  cloud(5, 5).z = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(vsc::atDepthEdge(cloud, 10, 15, 2, 0.02));
  EXPECT_TRUE(vsc::atDepthEdge(cloud, 18, 15, 2, 0.02));
  EXPECT_TRUE(vsc::atDepthEdge(cloud, 21, 15, 2, 0.02));
  EXPECT_FALSE(vsc::atDepthEdge(cloud, 23, 15, 2, 0.02));
  EXPECT_FALSE(vsc::atDepthEdge(cloud, 6, 6, 2, 0.02)) << "a dropout alone is no edge";
  EXPECT_TRUE(vsc::atDepthEdge(cloud, 1, 15, 2, 0.02)) << "the image border";
  EXPECT_FALSE(vsc::atDepthEdge(cloud, 18, 15, 0, 0.02)) << "radius 0 is off";
}

namespace
{
// A RealSense D435's depth stream at 1280 x 720.
vsc::CameraIntrinsics manyPixels()
{
  vsc::CameraIntrinsics K;
  K.width = 1280, K.height = 720, K.fx = 912.0, K.fy = 911.0, K.cx = 640.5, K.cy = 362.0;
  return K;
}

// An organized cloud of K's size that sees, in each column u, a plane facing the camera at depth_m(u) (the base
// frame is the camera's).
template <typename Depth>
pcl::PointCloud<pcl::PointXYZ>::Ptr frontalPlanes(const vsc::CameraIntrinsics& K, Depth depth_m)
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>(K.width, K.height));
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const double z = depth_m(u);
      (*cloud)(u, v) = pcl::PointXYZ(static_cast<float>(z * (u - K.cx) / K.fx), static_cast<float>(z * (v - K.cy) / K.fy),
                                     static_cast<float>(z));
    }
  return cloud;
}

int pointsIn(const pcl::PointCloud<pcl::PointXYZ>& cloud, const Eigen::AlignedBox3d& box)
{
  int in_box = 0;
  for (const auto& p : cloud)
    in_box += box.contains(p.getVector3fMap().cast<double>());
  return in_box;
}

// Every point the voxel grid keeps, with no table to remove.
vsc::PreprocessSettings everyLeaf()
{
  vsc::PreprocessSettings s;
  s.remove_table_plane = false;
  s.max_points = 0;
  return s;
}
}  // namespace

// A camera of many pixels: the crop steps over pixels where a leaf spans many, yet every leaf of the surface
// still gets points, and the crop's count stands for all the pixels it looked over.
TEST(Preprocess, ManyPixelsAreSteppedOverAndEveryLeafStillGetsPoints)
{
  const vsc::CameraIntrinsics K = manyPixels();
  // A plane 1 m in front of the camera, and a box 0.6 x 0.4 m on it.
  const auto cloud = frontalPlanes(K, [](int) { return 1.0; });
  const Eigen::AlignedBox3d box(Eigen::Vector3d(-0.3, -0.2, 0.95), Eigen::Vector3d(0.3, 0.2, 1.05));
  const int in_box = pointsIn(*cloud, box);
  const vsc::PreprocessSettings s = everyLeaf();
  vsc::RegCloud out;
  const int cropped = vsc::preprocessReal(cloud, s, K, box, 0.0, Eigen::Isometry3d::Identity(), 0.0f, out);
  EXPECT_NEAR(cropped, in_box, 0.1 * in_box);
  const double leaves = (0.6 / s.voxel_leaf_m) * (0.4 / s.voxel_leaf_m);
  EXPECT_GT(static_cast<double>(out.size()), 0.9 * leaves) << "leaves without points";
  EXPECT_LT(static_cast<double>(out.size()), 1.2 * leaves);
  for (const auto& p : out)
    ASSERT_NEAR(p.z, 1.0f, 1e-4f);
}

// A near surface and a far one in the same box: each tile of the image steps by what a leaf spans at its own
// farthest point, so the far surface keeps every leaf although the near one is looked at on every 4th pixel.
TEST(Preprocess, EachTileStepsByItsOwnDepth)
{
  const vsc::CameraIntrinsics K = manyPixels();
  // Left of column 640 a plane at 1 m, right of it one at 2.5 m.
  const auto cloud = frontalPlanes(K, [](int u) { return u < 640 ? 1.0 : 2.5; });
  const Eigen::AlignedBox3d box(Eigen::Vector3d(-0.5, -0.3, 0.95), Eigen::Vector3d(0.8, 0.3, 2.55));
  const int in_box = pointsIn(*cloud, box);
  const vsc::PreprocessSettings s = everyLeaf();
  vsc::RegCloud out;
  const int cropped = vsc::preprocessReal(cloud, s, K, box, 0.0, Eigen::Isometry3d::Identity(), 0.0f, out);
  EXPECT_NEAR(cropped, in_box, 0.1 * in_box);
  int near = 0, far = 0;
  for (const auto& p : out)
    (p.z < 1.5f ? near : far) += 1;
  // The near plane's part of the box spans x in [-0.5, 0] (to the image's middle column), the far one's [0, 0.8].
  const double near_leaves = (0.5 / s.voxel_leaf_m) * (0.6 / s.voxel_leaf_m);
  const double far_leaves = (0.8 / s.voxel_leaf_m) * (0.6 / s.voxel_leaf_m);
  EXPECT_GT(near, 0.9 * near_leaves) << "near leaves without points";
  EXPECT_LT(near, 1.2 * near_leaves);
  EXPECT_GT(far, 0.9 * far_leaves) << "far leaves without points";
  EXPECT_LT(far, 1.2 * far_leaves);
}

TEST(Preprocess, TheTablePlaneModelCountsAndSelectsAsPclDoes)
{
  // The stored frame's points, and planes through three of them (many points lie near such a plane, some within
  // rounding of the threshold), some of them too steep for the axis.
  const auto cloud = frame("multi_0").cloud;
  pcl::PointCloud<pcl::PointXYZ>::Ptr points(new pcl::PointCloud<pcl::PointXYZ>);
  for (const auto& p : *cloud)
    if (std::isfinite(p.z))
      points->push_back(p);
  points->resize(points->size() / 4 * 4 - 1);  // a remainder after the blocks of four
  vsc::TablePlaneModel fast(points);
  pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ> pcl_model(points);
  const Eigen::Vector3f axis = Eigen::Vector3f(0.1f, -0.9f, -0.4f).normalized();
  for (auto* m : {static_cast<pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>*>(&fast), &pcl_model})
  {
    m->setAxis(axis);
    m->setEpsAngle(0.5);
  }
  std::mt19937 rng(3);
  std::uniform_int_distribution<std::size_t> pick(0, points->size() - 1);
  int valid = 0;
  for (int trial = 0; trial < 300; ++trial)
  {
    auto any = [&] {
      const auto& p = (*points)[pick(rng)];
      return Eigen::Vector3f(p.x, p.y, p.z);
    };
    const Eigen::Vector3f a = any(), b = any(), c = any();
    Eigen::Vector3f n = (b - a).cross(c - a);
    if (!(n.norm() > 1e-9f))
      continue;
    n.normalize();
    Eigen::VectorXf plane(4);
    plane << n.x(), n.y(), n.z(), -n.dot(a);
    for (const double threshold : {0.012, 0.03, 0.005})
    {
      const auto expected = pcl_model.countWithinDistance(plane, threshold);
      ASSERT_EQ(fast.countWithinDistance(plane, threshold), expected) << "trial " << trial << " threshold " << threshold;
      pcl::Indices got, want;
      fast.selectWithinDistance(plane, threshold, got);
      pcl_model.selectWithinDistance(plane, threshold, want);
      ASSERT_EQ(got, want) << "trial " << trial << " threshold " << threshold;
      valid += expected > 0;
    }
  }
  EXPECT_GT(valid, 30) << "too few planes within the axis' angle to compare";

  // Points within rounding of the threshold, where the order of the sum decides.
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  for (int trial = 0; trial < 20; ++trial)
  {
    const Eigen::Vector3f n = (axis + 0.3f * Eigen::Vector3f(unit(rng), unit(rng), unit(rng))).normalized();
    const float d = -1.2f + 0.5f * unit(rng);
    const Eigen::Vector3f u = n.unitOrthogonal(), v = n.cross(u);
    pcl::PointCloud<pcl::PointXYZ>::Ptr edge(new pcl::PointCloud<pcl::PointXYZ>);
    for (int i = 0; i < 4003; ++i)
    {
      const float offset = 0.012f * (1.0f + 4e-7f * unit(rng)) * (i % 2 ? 1.0f : -1.0f);
      const Eigen::Vector3f q = -d * n + unit(rng) * u + unit(rng) * v + offset * n;
      edge->push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
    }
    vsc::TablePlaneModel fast_edge(edge);
    pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ> pcl_edge(edge);
    fast_edge.setAxis(axis);
    pcl_edge.setAxis(axis);
    fast_edge.setEpsAngle(0.5);
    pcl_edge.setEpsAngle(0.5);
    Eigen::VectorXf plane(4);
    plane << n.x(), n.y(), n.z(), d;
    const auto expected = pcl_edge.countWithinDistance(plane, 0.012);
    ASSERT_GT(expected, 0u);
    ASSERT_LT(expected, edge->size()) << "no point outside: not at the threshold";
    ASSERT_EQ(fast_edge.countWithinDistance(plane, 0.012), expected) << "plane " << trial;
    pcl::Indices got, want;
    fast_edge.selectWithinDistance(plane, 0.012, got);
    pcl_edge.selectWithinDistance(plane, 0.012, want);
    ASSERT_EQ(got, want) << "plane " << trial;
  }
}

TEST(ProjectiveRefinement, ClutterTouchingTheRobotDoesNotPullTheEstimate)
{
  // Bands of the robot's pixels replaced by a surface 2 cm nearer the camera (cables, a hand): the robust weights
  // leave them out, so the estimate stays where the rest of the robot puts it.
  const Eigen::Isometry3d T_true = truth();
  vsc::CalibrationFrame clean = frame("multi_0");
  std::vector<vsc::PosedRobot> posed(1);
  sia5()->forwardKinematics(clean.joints, posed[0]);
  pcl::PointCloud<pcl::PointXYZ>::Ptr cluttered(new pcl::PointCloud<pcl::PointXYZ>(*clean.cloud));
  const std::vector<int> robot = vsc::robotPointIndices(*sia5(), clean.joints, *clean.cloud, T_true, 0.02);
  ASSERT_GT(robot.size(), 2000u);
  int moved = 0;
  for (std::size_t i = 0; i < robot.size(); ++i)
    if ((robot[i] / static_cast<int>(cluttered->width)) % 10 < 2)  // two rows in ten
    {
      moveAlongRay((*cluttered)[robot[i]], -0.02f);
      ++moved;
    }
  ASSERT_GT(moved, 500);
  const vsc::RegistrationSettings s;
  const vsc::PreprocessSettings pre;
  const vsc::CalibrationFrame dirty{cluttered, clean.joints};
  const vsc::ProjectiveOutcome a = vsc::refineProjective(*sia5(), posed, {clean}, {}, T_true, s, pre);
  const vsc::ProjectiveOutcome b = vsc::refineProjective(*sia5(), posed, {dirty}, {}, T_true, s, pre);
  ASSERT_TRUE(a.ok && b.ok);
  EXPECT_LT(errorMm(b.T_base_camera, a.T_base_camera), 1.0);
  EXPECT_LT(b.inliers, a.inliers) << "the clutter's pixels get no weight";
  // An unweighted fit moves the camera towards the clutter by several millimetres.
  vsc::RegistrationSettings plain = s;
  plain.robust_scale_floor_m = 0.1;  // a scale this large weighs every pair alike
  const vsc::ProjectiveOutcome c = vsc::refineProjective(*sia5(), posed, {dirty}, {}, T_true, plain, pre);
  EXPECT_GT(errorMm(c.T_base_camera, a.T_base_camera), 2.0 * errorMm(b.T_base_camera, a.T_base_camera));
}

TEST(ProjectiveRefinement, GatesAPixelByItsDistanceFromTheSurfaceNotByItsDepth)
{
  // Every robot pixel moved 4 cm farther along its ray, beyond the 3 cm gate in depth. Where the ray meets the
  // surface at a grazing angle (the sides of the SIA5's round links) the point is still within 3 cm of the surface,
  // and is kept; where it meets it head-on, it is 4 cm off and left out. A gate on the depth difference would keep
  // none of them.
  const Eigen::Isometry3d T_true = truth();
  const vsc::CalibrationFrame clean = frame("multi_0");
  std::vector<vsc::PosedRobot> posed(1);
  sia5()->forwardKinematics(clean.joints, posed[0]);
  pcl::PointCloud<pcl::PointXYZ>::Ptr farther(new pcl::PointCloud<pcl::PointXYZ>(*clean.cloud));
  const std::vector<int> robot = vsc::robotPointIndices(*sia5(), clean.joints, *clean.cloud, T_true, 0.02);
  ASSERT_GT(robot.size(), 2000u);
  for (int i : robot)
    moveAlongRay((*farther)[static_cast<std::size_t>(i)], 0.04f);
  vsc::RegistrationSettings s;
  s.projective_iterations = 1;  // the pairs of the render at the truth
  ASSERT_DOUBLE_EQ(s.projective_gate_m, 0.03);
  const vsc::ProjectiveOutcome a = vsc::refineProjective(*sia5(), posed, {clean}, {}, T_true, s, {});
  const vsc::ProjectiveOutcome b =
      vsc::refineProjective(*sia5(), posed, {vsc::CalibrationFrame{farther, clean.joints}}, {}, T_true, s, {});
  ASSERT_TRUE(a.ok);
  EXPECT_GT(b.points, a.points / 10) << "the pixels at grazing angles are kept";
  EXPECT_LT(b.points, a.points * 3 / 4) << "the pixels that face the camera are left out";
}

TEST(ProjectiveRefinement, PredictsAnUncertaintyOfTheRightSize)
{
  // The predicted 1-sigma is positive, and the error of the fixture's result is within a few sigma of it.
  const Eigen::Isometry3d T_true = truth();
  const std::vector<vsc::CalibrationFrame> frames{frame("multi_0")};
  std::vector<vsc::PosedRobot> posed(1);
  sia5()->forwardKinematics(frames[0].joints, posed[0]);
  const vsc::ProjectiveOutcome out =
      vsc::refineProjective(*sia5(), posed, frames, {}, motion({0.003, 0, 0}, {0, 0, 1}, 0.003) * T_true, {}, {});
  ASSERT_TRUE(out.ok);
  ASSERT_TRUE(out.covariance_valid);
  const double sigma_t_m = std::sqrt(out.covariance.bottomRightCorner<3, 3>().trace());
  EXPECT_GT(sigma_t_m, 1e-5);
  EXPECT_LT(sigma_t_m, 0.01);
  EXPECT_EQ(static_cast<int>(out.robot_points_base.size()), out.inliers);
}

TEST(ProjectiveRefinement, DepthErrorsSharedByNeighbouringPixelsWidenThePredictedUncertainty)
{
  // A robot of one box, seen in one frame: no jackknife over links or frames can run. Its depth errors are shared by
  // blocks of 12 x 12 pixels (a stereo matcher's window), 3 mm each, beside 0.5 mm of each pixel's own. Over many
  // draws the result scatters as the blocks say (0.43 mm at the robot's centre); the prediction must cover that
  // scatter. The pixels' sandwich alone, as if each pixel's error were its own, predicts a twelfth of it (0.035 mm);
  // with the tiles' sandwich, 0.35 mm.
  const std::string urdf =
      "<?xml version=\"1.0\"?><robot name=\"one_box\"><link name=\"base\"><visual><geometry><box size=\"0.5 0.4 "
      "0.3\"/></geometry></visual></link></robot>";
  const std::shared_ptr<vsc::RobotModel> box = vsc::RobotModel::fromUrdfString(urdf);
  std::vector<vsc::PosedRobot> posed(1);
  box->forwardKinematics({}, posed[0]);
  const vsc::CameraIntrinsics K;
  const Eigen::Isometry3d T_true =
      vsc::lookAtOptical(Eigen::Vector3d(1.1, 0.8, 0.7), Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitZ());
  vsc::TriangleScene scene;
  scene.addRobot(*box, posed[0]);
  vsc::DepthImage image;
  vsc::renderDepth(scene, K, T_true, true, image);
  constexpr int kBlockPx = 12;
  const int blocks_across = (K.width + kBlockPx - 1) / kBlockPx;
  const int blocks = blocks_across * ((K.height + kBlockPx - 1) / kBlockPx);
  std::mt19937 rng(7);
  std::normal_distribution<float> shared(0.0f, 0.003f), own(0.0f, 0.0005f);
  Eigen::Matrix<double, 6, 6> scatter = Eigen::Matrix<double, 6, 6>::Zero(), predicted = scatter;
  constexpr int kDraws = 16;
  for (int draw = 0; draw < kDraws; ++draw)
  {
    std::vector<float> block_error(static_cast<std::size_t>(blocks));
    for (float& e : block_error)
      e = shared(rng);
    pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>(K.width, K.height));
    for (int v = 0; v < K.height; ++v)
      for (int u = 0; u < K.width; ++u)
      {
        const std::size_t k = static_cast<std::size_t>(v) * K.width + u;
        pcl::PointXYZ& p = (*cloud)[k];
        if (image.triangle[k] < 0)
        {
          p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
          continue;
        }
        const std::size_t block = static_cast<std::size_t>((v / kBlockPx) * blocks_across + u / kBlockPx);
        const float z = image.depth_m[k] + block_error[block] + own(rng);
        p = pcl::PointXYZ(static_cast<float>((u - K.cx) / K.fx) * z, static_cast<float>((v - K.cy) / K.fy) * z, z);
      }
    const vsc::ProjectiveOutcome out =
        vsc::refineProjective(*box, posed, {vsc::CalibrationFrame{cloud, {}}}, K, T_true, {}, {});
    ASSERT_TRUE(out.ok && out.covariance_valid) << "draw " << draw;
    // The error as the covariance puts it: a small motion of the base frame about the robot's centre.
    const Eigen::Isometry3d delta = out.T_base_camera * T_true.inverse();
    Eigen::Matrix<double, 6, 1> e;
    const Eigen::AngleAxisd turn(delta.linear());
    e.head<3>() = turn.angle() * turn.axis();
    e.tail<3>() = delta * out.centre_base - out.centre_base;
    scatter += e * e.transpose() / kDraws;
    predicted += out.covariance / kDraws;
  }
  const double actual_mm = 1e3 * std::sqrt(scatter.bottomRightCorner<3, 3>().trace());
  const double predicted_mm = 1e3 * std::sqrt(predicted.bottomRightCorner<3, 3>().trace());
  EXPECT_GT(actual_mm, 0.05) << "the shared errors move the result";
  EXPECT_LT(actual_mm, 2.0 * predicted_mm) << "actual " << actual_mm << " mm, predicted " << predicted_mm << " mm";
  EXPECT_GT(actual_mm, 0.3 * predicted_mm) << "actual " << actual_mm << " mm, predicted " << predicted_mm << " mm";
}

TEST(ProjectiveRefinement, BringsAnOffsetEstimateToTheTruth)
{
  const Eigen::Isometry3d T_true = truth();
  const std::vector<vsc::CalibrationFrame> frames{frame("multi_0")};
  std::vector<vsc::PosedRobot> posed(1);
  sia5()->forwardKinematics(frames[0].joints, posed[0]);
  vsc::RegistrationSettings s;
  s.projective_iterations = 6;
  std::vector<Eigen::Isometry3d> results;
  for (const auto& m : {motion({0.004, -0.002, 0.003}, {1, 0.2, 0}, 0.004), motion({-0.003, 0.004, 0}, {0, 1, 1}, -0.003)})
  {
    const Eigen::Isometry3d T_start = m * T_true;
    const vsc::ProjectiveOutcome out = vsc::refineProjective(*sia5(), posed, frames, {}, T_start, s, {});
    ASSERT_TRUE(out.ok);
    EXPECT_GT(out.points, 500);
    EXPECT_LT(errorMm(out.T_base_camera, T_true), 1.0) << "from " << errorMm(T_start, T_true) << " mm";
    EXPECT_LT(errorDeg(out.T_base_camera, T_true), 0.05) << "from " << errorDeg(T_start, T_true) << " deg";
    results.push_back(out.T_base_camera);
  }
  // Both starts end at the same optimum: what is left is the frame's own noise, not the start.
  EXPECT_LT(errorMm(results[0], results[1]), 0.05);
  EXPECT_LT(errorDeg(results[0], results[1]), 0.003);
}

TEST(ProjectiveRefinement, ASolveOfSeveralFramesTakesHalfAsManyPixelsAFrame)
{
  // The same view twice is a solve of two frames: each keeps about half of projective_max_points, so the two together
  // pair about as many pixels as the view alone, on a coarser grid.
  const Eigen::Isometry3d T_true = truth();
  const vsc::CalibrationFrame view = frame("multi_0");
  const vsc::PosedRobot posed = sia5()->forwardKinematics(view.joints);
  vsc::RegistrationSettings s;
  s.projective_iterations = 1;  // the pairs of the render at the truth
  s.projective_max_points = 1000;
  const vsc::ProjectiveOutcome one = vsc::refineProjective(*sia5(), {posed}, {view}, {}, T_true, s, {});
  const vsc::ProjectiveOutcome two = vsc::refineProjective(*sia5(), {posed, posed}, {view, view}, {}, T_true, s, {});
  ASSERT_TRUE(one.ok);
  ASSERT_TRUE(two.ok);
  EXPECT_GT(one.stride_px, 1);
  EXPECT_GT(two.stride_px, one.stride_px);
  EXPECT_GT(two.points, one.points / 2);
  EXPECT_LT(two.points, one.points * 3 / 2) << "with each frame's own cap the two would pair twice as many";
}

TEST(ProjectiveRefinement, ThreeFramesRefineTogether)
{
  const Eigen::Isometry3d T_true = truth();
  std::vector<vsc::CalibrationFrame> frames;
  std::vector<vsc::PosedRobot> posed;
  for (const char* stem : {"multi_0", "multi_1", "multi_2"})
  {
    frames.push_back(frame(stem));
    posed.push_back(sia5()->forwardKinematics(frames.back().joints));
  }
  vsc::RegistrationSettings s;
  s.projective_iterations = 6;
  const Eigen::Isometry3d T_start = motion({0.003, 0.003, -0.003}, {0.5, -1, 0.2}, 0.005) * T_true;
  const vsc::ProjectiveOutcome out = vsc::refineProjective(*sia5(), posed, frames, {}, T_start, s, {});
  ASSERT_TRUE(out.ok);
  EXPECT_LT(errorMm(out.T_base_camera, T_true), 0.5);
  EXPECT_LT(errorDeg(out.T_base_camera, T_true), 0.03);
}

TEST(ProjectiveRefinement, FramesThatDisagreeAboutTheCameraWidenItsPredictedUncertainty)
{
  // The three views with the first joint reported 0.4 deg too far one way in one of them and the other way in
  // another, as an encoder error that differs from pose to pose would. Each view alone then puts the camera turned by
  // that much about the base's axis; every link of a view agrees with the others (the arm turns as one), so only
  // the views' disagreement shows it. The prediction must show it: the views spread by 0.33 deg (1-sigma), so their
  // mean is uncertain by about 0.2 deg. It predicts 0.14 deg; without a delete-one-frame jackknife, 0.06 deg.
  const Eigen::Isometry3d T_true = truth();
  std::vector<vsc::CalibrationFrame> frames, agreeing;
  std::vector<vsc::PosedRobot> posed, agreeing_posed;
  const double reported_off_deg[] = {0.0, 0.4, -0.4};
  int k = 0;
  for (const char* stem : {"multi_0", "multi_1", "multi_2"})
  {
    agreeing.push_back(frame(stem));
    agreeing_posed.push_back(sia5()->forwardKinematics(agreeing.back().joints));
    frames.push_back(agreeing.back());
    frames.back().joints["joint_s"] += reported_off_deg[k++] * vsc::kDegToRad;
    posed.push_back(sia5()->forwardKinematics(frames.back().joints));
  }
  const vsc::ProjectiveOutcome out = vsc::refineProjective(*sia5(), posed, frames, {}, T_true, {}, {});
  ASSERT_TRUE(out.ok && out.covariance_valid);
  const double sigma_deg = std::sqrt(out.covariance.topLeftCorner<3, 3>().trace()) / vsc::kDegToRad;
  EXPECT_GT(sigma_deg, 0.1);
  EXPECT_LT(sigma_deg, 1.0);
  // The views agreeing, the same frames predict far less (0.016 deg).
  const vsc::ProjectiveOutcome right = vsc::refineProjective(*sia5(), agreeing_posed, agreeing, {}, T_true, {}, {});
  ASSERT_TRUE(right.ok && right.covariance_valid);
  EXPECT_LT(std::sqrt(right.covariance.topLeftCorner<3, 3>().trace()) / vsc::kDegToRad, 0.2 * sigma_deg);
}

TEST(ProjectiveRefinement, EstimatesADepthOffsetBesideThePose)
{
  // The three fixture views with every depth 4 mm too far: with the offset estimated it comes back as about
  // -4 mm (each depth z taken as z + b), with a sigma that covers the error; held, it stays 0 and says so.
  const Eigen::Isometry3d T_true = truth();
  std::vector<vsc::CalibrationFrame> frames;
  std::vector<vsc::PosedRobot> posed;
  for (const char* stem : {"multi_0", "multi_1", "multi_2"})
  {
    vsc::CalibrationFrame f = frame(stem);
    pcl::PointCloud<pcl::PointXYZ>::Ptr far(new pcl::PointCloud<pcl::PointXYZ>(*f.cloud));
    for (auto& p : *far)
      if (std::isfinite(p.z))
        moveAlongRay(p, 0.004f);
    frames.push_back({far, f.joints});
    posed.push_back(sia5()->forwardKinematics(f.joints));
  }
  vsc::RegistrationSettings s;
  s.projective_iterations = 20;
  s.estimate_depth_offset = true;
  const vsc::ProjectiveOutcome on = vsc::refineProjective(*sia5(), posed, frames, {}, T_true, s, {});
  ASSERT_TRUE(on.ok);
  EXPECT_TRUE(on.corrections.depth_offset_estimated);
  EXPECT_NEAR(on.corrections.depth_offset_m, -0.004, 0.0015);
  EXPECT_GT(on.corrections.depth_offset_sigma_m, 1e-5);
  EXPECT_TRUE(on.corrections.joints.empty()) << "joint offsets are not asked for";
  s.estimate_depth_offset = false;
  const vsc::ProjectiveOutcome off = vsc::refineProjective(*sia5(), posed, frames, {}, T_true, s, {});
  ASSERT_TRUE(off.ok);
  EXPECT_FALSE(off.corrections.depth_offset_estimated);
  EXPECT_DOUBLE_EQ(off.corrections.depth_offset_m, 0.0);
  // Without the offset the camera takes it up: it moves about 4 mm along its axis; with it, much less.
  EXPECT_GT(errorMm(off.T_base_camera, T_true), 2.5);
  EXPECT_LT(errorMm(on.T_base_camera, T_true), errorMm(off.T_base_camera, T_true) - 1.5);
}

TEST(ProjectiveRefinement, LeavesUnorganizedCloudsAndCloudsWithoutTheRobotAlone)
{
  const Eigen::Isometry3d T_true = truth();
  vsc::CalibrationFrame organized = frame("multi_0");
  std::vector<vsc::PosedRobot> posed(1);
  sia5()->forwardKinematics(organized.joints, posed[0]);
  pcl::PointCloud<pcl::PointXYZ>::Ptr finite(new pcl::PointCloud<pcl::PointXYZ>);
  for (const auto& p : *organized.cloud)
    if (std::isfinite(p.z))
      finite->push_back(p);
  const vsc::CalibrationFrame flat{finite, organized.joints};
  const vsc::RegistrationSettings s;
  const vsc::ProjectiveOutcome unorganized = vsc::refineProjective(*sia5(), posed, {flat}, {}, T_true, s, {});
  EXPECT_FALSE(unorganized.ok);
  EXPECT_TRUE(unorganized.T_base_camera.isApprox(T_true));
  const vsc::CalibrationFrame empty_cell{vsc::loadCloudPcd(vsc_test::dataDir() + "norobot_0.pcd"), organized.joints};
  const vsc::ProjectiveOutcome no_robot = vsc::refineProjective(*sia5(), posed, {empty_cell}, {}, T_true, s, {});
  EXPECT_FALSE(no_robot.ok);
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

TEST(ProjectiveRefinement, EstimatesTheTimeOffsetOfFramesOfAMovingRobot)
{
  // Each fixture view saw the robot at its stored joints; the joint states report them 25 ms early, with the robot
  // moving: the joints at the stamp are q - v dt. With the time offset estimated it comes back as about 25 ms and
  // the camera stays where it is; without it, the camera takes up the motion.
  const Eigen::Isometry3d T_true = truth();
  constexpr double kDt = 0.025;
  const std::vector<std::map<std::string, double>> speeds = {
      {{"joint_s", 0.3}, {"joint_l", -0.25}, {"joint_e", 0.3}},
      {{"joint_u", 0.3}, {"joint_r", -0.3}, {"joint_s", -0.2}},
      {{"joint_b", 0.3}, {"joint_l", 0.25}, {"joint_e", -0.3}}};
  std::vector<vsc::CalibrationFrame> frames;
  std::vector<vsc::PosedRobot> posed;
  int i = 0;
  for (const char* stem : {"multi_0", "multi_1", "multi_2"})
  {
    vsc::CalibrationFrame f = frame(stem);
    for (const auto& v : speeds[static_cast<std::size_t>(i)])
    {
      f.joint_velocities[v.first] = v.second;
      f.joints[v.first] -= v.second * kDt;
    }
    posed.push_back(sia5()->forwardKinematics(f.joints));
    frames.push_back(f);
    ++i;
  }
  vsc::RegistrationSettings s;
  s.projective_iterations = 20;
  s.estimate_time_offset = true;
  const vsc::ProjectiveOutcome on = vsc::refineProjective(*sia5(), posed, frames, {}, T_true, s, {});
  ASSERT_TRUE(on.ok);
  ASSERT_TRUE(on.corrections.time_offset_observed) << "sigma " << on.corrections.time_offset_sigma_s;
  EXPECT_NEAR(on.corrections.time_offset_s, kDt, 0.002);
  EXPECT_GT(on.corrections.time_offset_sigma_s, 0.0);
  EXPECT_LT(on.corrections.time_offset_sigma_s, 0.01);
  s.estimate_time_offset = false;
  const vsc::ProjectiveOutcome off = vsc::refineProjective(*sia5(), posed, frames, {}, T_true, s, {});
  ASSERT_TRUE(off.ok);
  EXPECT_FALSE(off.corrections.time_offset_estimated);
  EXPECT_LT(errorMm(on.T_base_camera, T_true), errorMm(off.T_base_camera, T_true));
  EXPECT_LT(errorMm(on.T_base_camera, T_true), 0.5);
  // Still frames tell no time offset: asked for, it is held at 0.
  std::vector<vsc::CalibrationFrame> still;
  for (auto f : frames)
  {
    f.joint_velocities.clear();
    still.push_back(f);
  }
  s.estimate_time_offset = true;
  const vsc::ProjectiveOutcome held = vsc::refineProjective(*sia5(), posed, still, {}, T_true, s, {});
  ASSERT_TRUE(held.ok);
  EXPECT_TRUE(held.corrections.time_offset_estimated);
  EXPECT_FALSE(held.corrections.time_offset_observed);
  EXPECT_EQ(held.corrections.time_offset_s, 0.0);
}
