// Tests of the virtual sensor: the z-buffer renderer, visibility (occlusion and back faces), the
// `visible` scan (points on the surface, normals, link indices) and the `surface` sampler (density,
// uniformity, determinism). Geometry comes from inline URDF strings with box primitives, or from
// hand-built triangle scenes, so every expected value is computed analytically here.
#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <map>
#include <set>
#include <string>

using namespace virtual_sensor_calibration;

namespace
{
constexpr double kDepthTolM = 0.5e-3;  // analytic depth tolerance
constexpr double kSurfaceTolM = 2e-4;  // float round-off of a back-projected point, a few metres away

Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ())
{
  return lookAtOptical(eye, target, up);
}

Eigen::Isometry3d translation(double x, double y, double z)
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

std::string vec3(const Eigen::Vector3d& v)
{
  return std::to_string(v.x()) + " " + std::to_string(v.y()) + " " + std::to_string(v.z());
}

/// A URDF link with one box visual.
std::string boxLink(const std::string& name, const Eigen::Vector3d& size,
                    const Eigen::Vector3d& xyz = Eigen::Vector3d::Zero(), double yaw = 0.0)
{
  return "<link name=\"" + name + "\"><visual><origin xyz=\"" + vec3(xyz) + "\" rpy=\"0 0 " + std::to_string(yaw) +
         "\"/><geometry><box size=\"" + vec3(size) + "\"/></geometry></visual></link>";
}

std::string fixedJoint(const std::string& parent, const std::string& child, const Eigen::Vector3d& xyz)
{
  return "<joint name=\"" + parent + "_to_" + child + "\" type=\"fixed\"><parent link=\"" + parent +
         "\"/><child link=\"" + child + "\"/><origin xyz=\"" + vec3(xyz) + "\" rpy=\"0 0 0\"/></joint>";
}

std::string robot(const std::string& body)
{
  return "<?xml version=\"1.0\"?><robot name=\"test_robot\">" + body + "</robot>";
}

/// A box of half-size `h` in its own frame `T_base_box`.
struct Box
{
  Eigen::Isometry3d T_base_box;
  Eigen::Vector3d half;

  Eigen::Vector3d local(const Eigen::Vector3d& p_base) const { return T_base_box.inverse() * p_base; }

  /// Distance of a point to the box surface (0 on the surface, positive outside, negative inside).
  double surfaceDistance(const Eigen::Vector3d& p_base) const
  {
    const Eigen::Vector3d q = local(p_base).cwiseAbs() - half;
    if ((q.array() <= 0.0).all())
      return q.maxCoeff();
    return q.cwiseMax(0.0).norm();
  }

  /// The face (0..5: +x, -x, +y, -y, +z, -z) whose outward normal is `n_base`, -1 if none.
  int faceOfNormal(const Eigen::Vector3d& n_base, double tol = 1e-3) const
  {
    const Eigen::Vector3d n = T_base_box.linear().transpose() * n_base;
    for (int axis = 0; axis < 3; ++axis)
      for (int s = 0; s < 2; ++s)
      {
        Eigen::Vector3d e = Eigen::Vector3d::Zero();
        e[axis] = s == 0 ? 1.0 : -1.0;
        if ((n - e).norm() < tol)
          return 2 * axis + s;
      }
    return -1;
  }

  /// True when the point lies on the face `face` (within tol of its plane, inside its rectangle).
  bool onFace(const Eigen::Vector3d& p_base, int face, double tol) const
  {
    const Eigen::Vector3d q = local(p_base);
    const int axis = face / 2;
    const double sign = face % 2 == 0 ? 1.0 : -1.0;
    if (std::abs(sign * q[axis] - half[axis]) > tol)
      return false;
    for (int a = 0; a < 3; ++a)
      if (a != axis && std::abs(q[a]) > half[a] + tol)
        return false;
    return true;
  }

  Eigen::Vector3d faceNormal(int face) const
  {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[face / 2] = face % 2 == 0 ? 1.0 : -1.0;
    return T_base_box.linear() * e;
  }

  double faceArea(int face) const
  {
    const int axis = face / 2;
    double a = 1.0;
    for (int k = 0; k < 3; ++k)
      if (k != axis)
        a *= 2.0 * half[k];
    return a;
  }
};

Eigen::Vector3d position(const pcl::PointNormal& p) { return Eigen::Vector3d(p.x, p.y, p.z); }
Eigen::Vector3d normalOf(const pcl::PointNormal& p) { return Eigen::Vector3d(p.normal_x, p.normal_y, p.normal_z); }

/// A square of side `side` in the plane z = 0 of frame T_base_square, two triangles, normal +z of that frame.
TriangleMesh square(double side)
{
  TriangleMesh m;
  const float h = static_cast<float>(0.5 * side);
  m.vertices = {{-h, -h, 0.f}, {h, -h, 0.f}, {h, h, 0.f}, {-h, h, 0.f}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

/// Ray direction of pixel (u, v), z component 1, camera frame.
Eigen::Vector3d pixelRay(const CameraIntrinsics& K, int u, int v)
{
  return Eigen::Vector3d((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
}

bool sameBits(float a, float b) { return std::memcmp(&a, &b, sizeof(float)) == 0; }

}  // namespace

// ---- Intrinsics ------------------------------------------------------------------------------------------

TEST(CameraIntrinsics, DefaultsAreTheKinectV2DepthCamera)
{
  const CameraIntrinsics K;
  EXPECT_EQ(K.width, 512);
  EXPECT_EQ(K.height, 424);
  EXPECT_NEAR(K.fx, 365.5, 1.0);
  EXPECT_NEAR(K.fy, 365.5, 1.0);
  // Horizontal field of view about 70 degrees.
  const double hfov_deg = 2.0 * std::atan(0.5 * K.width / K.fx) * 180.0 / M_PI;
  EXPECT_NEAR(hfov_deg, 70.0, 2.0);
}

TEST(CameraIntrinsics, ScaledKeepsTheFieldOfView)
{
  const CameraIntrinsics K;
  for (double fraction : {1.0, 0.5, 0.25, 0.3, 0.77})
  {
    SCOPED_TRACE("fraction " + std::to_string(fraction));
    const CameraIntrinsics S = K.scaled(fraction);
    EXPECT_EQ(S.width, static_cast<int>(std::lround(K.width * fraction)));
    EXPECT_EQ(S.height, static_cast<int>(std::lround(K.height * fraction)));
    // The image borders (pixel edges at -0.5 and size - 0.5) are seen under the same angles.
    EXPECT_NEAR((-0.5 - S.cx) / S.fx, (-0.5 - K.cx) / K.fx, 1e-9);
    EXPECT_NEAR((S.width - 0.5 - S.cx) / S.fx, (K.width - 0.5 - K.cx) / K.fx, 1e-9);
    EXPECT_NEAR((-0.5 - S.cy) / S.fy, (-0.5 - K.cy) / K.fy, 1e-9);
    EXPECT_NEAR((S.height - 0.5 - S.cy) / S.fy, (K.height - 0.5 - K.cy) / K.fy, 1e-9);
    // The optical axis stays at the image centre.
    EXPECT_NEAR((S.cx + 0.5) / S.width, (K.cx + 0.5) / K.width, 1e-9);
    EXPECT_NEAR((S.cy + 0.5) / S.height, (K.cy + 0.5) / K.height, 1e-9);
  }
  const CameraIntrinsics half = K.scaled(0.5);
  EXPECT_EQ(half.width, 256);
  EXPECT_EQ(half.height, 212);
  EXPECT_NEAR(half.fx, 0.5 * K.fx, 1e-9);
}

// ---- Analytic depth -------------------------------------------------------------------------------------

TEST(RenderDepth, FrontoParallelPlaneHasConstantDepthInEveryPixel)
{
  const CameraIntrinsics K;
  for (double distance : {0.8, 1.5, 3.0, 4.4})
  {
    SCOPED_TRACE("distance " + std::to_string(distance));
    // A 20 m square facing the camera (its normal -z of the camera), camera at the origin.
    TriangleScene scene;
    Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
    T.translation() = Eigen::Vector3f(0.f, 0.f, static_cast<float>(distance));
    T.linear() = Eigen::AngleAxisf(static_cast<float>(M_PI), Eigen::Vector3f::UnitX()).toRotationMatrix();
    scene.add(square(20.0), T, 3);
    ASSERT_EQ(scene.size(), 2u);
    DepthImage depth;
    renderDepth(scene, K, Eigen::Isometry3d::Identity(), true, depth);
    ASSERT_EQ(depth.width, K.width);
    ASSERT_EQ(depth.height, K.height);
    ASSERT_EQ(depth.depth_m.size(), static_cast<std::size_t>(K.width * K.height));
    ASSERT_EQ(depth.triangle.size(), depth.depth_m.size());
    int hits = 0;
    double worst = 0.0;
    for (std::size_t k = 0; k < depth.depth_m.size(); ++k)
    {
      if (depth.triangle[k] < 0)
        continue;
      ++hits;
      worst = std::max(worst, std::abs(depth.depth_m[k] - distance));
    }
    EXPECT_EQ(hits, K.width * K.height);  // the square covers the whole view
    EXPECT_LT(worst, kDepthTolM);
  }
}

TEST(RenderDepth, PlaneSeenFromAPosedCameraMatchesTheAnalyticDepth)
{
  // The same check with the camera and the plane both away from the base origin: the plane is
  // perpendicular to the optical axis, 2.3 m in front of the camera.
  const CameraIntrinsics K = CameraIntrinsics().scaled(0.5);
  const Eigen::Vector3d eye(1.0, -2.0, 0.7);
  const Eigen::Vector3d axis = Eigen::Vector3d(-0.4, 0.8, -0.2).normalized();
  const Eigen::Isometry3d T_base_camera = lookAt(eye, eye + axis);
  const double distance = 2.3;
  Eigen::Isometry3d T_base_plane = T_base_camera * translation(0.0, 0.0, distance);
  T_base_plane.linear() = T_base_plane.linear() * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  TriangleScene scene;
  scene.add(square(20.0), T_base_plane.cast<float>(), 0);
  DepthImage depth;
  renderDepth(scene, K, T_base_camera, true, depth);
  int hits = 0;
  double worst = 0.0;
  for (std::size_t k = 0; k < depth.depth_m.size(); ++k)
    if (depth.triangle[k] >= 0)
    {
      ++hits;
      worst = std::max(worst, std::abs(depth.depth_m[k] - distance));
    }
  EXPECT_EQ(hits, K.width * K.height);
  EXPECT_LT(worst, kDepthTolM);
}

TEST(RenderDepth, TiltedPlaneMatchesRayPlaneIntersection)
{
  const CameraIntrinsics K;
  // A plane through (0, 0.1, 2) in the camera frame, turned 35 degrees about y and 10 about x, facing the camera.
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.61, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.17, Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  const Eigen::Vector3d p0(0.0, 0.1, 2.0);
  Eigen::Isometry3d T_camera_plane = Eigen::Isometry3d::Identity();
  T_camera_plane.linear() = R;
  T_camera_plane.translation() = p0;
  const Eigen::Vector3d n = R.col(2);  // the square's normal in the camera frame
  ASSERT_LT(n.z(), 0.0);  // faces the camera
  TriangleScene scene;
  scene.add(square(30.0), T_camera_plane.cast<float>(), 0);
  DepthImage depth;
  renderDepth(scene, K, Eigen::Isometry3d::Identity(), true, depth);

  int hits = 0;
  double worst = 0.0, min_z = 1e9, max_z = 0.0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * K.width + u;
      const Eigen::Vector3d d = pixelRay(K, u, v);
      const double z = n.dot(p0) / n.dot(d);  // ray-plane intersection, depth along the optical axis
      ASSERT_GT(z, 0.0);
      ASSERT_GE(depth.triangle[k], 0) << "pixel " << u << ", " << v;
      ++hits;
      worst = std::max(worst, std::abs(depth.depth_m[k] - z));
      min_z = std::min(min_z, z);
      max_z = std::max(max_z, z);
    }
  EXPECT_EQ(hits, K.width * K.height);
  EXPECT_LT(worst, kDepthTolM);
  EXPECT_GT(max_z - min_z, 1.0);  // the depth does vary across the image
}

TEST(RenderDepth, BoxFrontFaceAtKnownDistance)
{
  const CameraIntrinsics K;
  // A 0.4 m cube centred 2 m in front of the camera: only its front face (z = 1.8) is visible.
  TriangleScene scene;
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.translation() = Eigen::Vector3f(0.f, 0.f, 2.f);
  scene.add(makeBox(Eigen::Vector3d(0.4, 0.4, 0.4)), T, 5);
  DepthImage depth;
  renderDepth(scene, K, Eigen::Isometry3d::Identity(), true, depth);
  const double front = 1.8, half = 0.2;
  const double margin = 1.0;  // pixels: skip the silhouette's boundary
  int inside = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * K.width + u;
      const Eigen::Vector3d d = pixelRay(K, u, v);
      // Where the ray meets the plane z = 1.8, in pixels from the face's border.
      const double px = (half - std::abs(d.x() * front)) / front * K.fx;
      const double py = (half - std::abs(d.y() * front)) / front * K.fy;
      if (px > margin && py > margin)
      {
        ++inside;
        ASSERT_GE(depth.triangle[k], 0) << "pixel " << u << ", " << v;
        EXPECT_EQ(scene.tag[depth.triangle[k]], 5);
        EXPECT_NEAR(depth.depth_m[k], front, kDepthTolM);
        EXPECT_NEAR(scene.normal[depth.triangle[k]].z(), -1.0, 1e-5);  // the front face
      }
      else if (px < -margin || py < -margin)
      {
        EXPECT_EQ(depth.triangle[k], -1) << "pixel " << u << ", " << v;
        EXPECT_TRUE(std::isnan(depth.depth_m[k]));
      }
    }
  // The face spans 0.4 / 1.8 * fx = 81 pixels a side.
  EXPECT_GT(inside, 75 * 75);
}

// ---- Visibility -----------------------------------------------------------------------------------------

TEST(Visibility, SingleBackFacingTriangleIsCulled)
{
  const CameraIntrinsics K = CameraIntrinsics().scaled(0.5);
  // A triangle 1.5 m ahead whose normal points away from the camera (+z).
  TriangleMesh tri;
  tri.vertices = {{-0.5f, -0.5f, 0.f}, {0.5f, -0.5f, 0.f}, {0.f, 0.5f, 0.f}};
  tri.triangles = {{0, 1, 2}};
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.translation() = Eigen::Vector3f(0.f, 0.f, 1.5f);
  TriangleScene away;
  away.add(tri, T, 0);
  ASSERT_EQ(away.size(), 1u);
  ASSERT_GT(away.normal[0].z(), 0.99f);

  DepthImage depth;
  renderDepth(away, K, Eigen::Isometry3d::Identity(), true, depth);
  int hits = 0;
  for (std::size_t k = 0; k < depth.triangle.size(); ++k)
    hits += depth.triangle[k] >= 0 || !std::isnan(depth.depth_m[k]);
  EXPECT_EQ(hits, 0);

  // Without culling the same triangle is drawn, at the right depth.
  renderDepth(away, K, Eigen::Isometry3d::Identity(), false, depth);
  hits = 0;
  for (std::size_t k = 0; k < depth.triangle.size(); ++k)
    if (depth.triangle[k] >= 0)
    {
      ++hits;
      EXPECT_NEAR(depth.depth_m[k], 1.5, kDepthTolM);
    }
  EXPECT_GT(hits, 1000);

  // Turned towards the camera, it is drawn with culling on.
  Eigen::Isometry3f T_flipped = T;
  T_flipped.linear() = Eigen::AngleAxisf(static_cast<float>(M_PI), Eigen::Vector3f::UnitY()).toRotationMatrix();
  TriangleScene towards;
  towards.add(tri, T_flipped, 0);
  ASSERT_LT(towards.normal[0].z(), -0.99f);
  renderDepth(towards, K, Eigen::Isometry3d::Identity(), true, depth);
  int front_hits = 0;
  for (std::size_t k = 0; k < depth.triangle.size(); ++k)
    front_hits += depth.triangle[k] >= 0;
  EXPECT_NEAR(front_hits, hits, 0.01 * hits);  // the same (symmetric) outline
}

TEST(Visibility, BoxBehindAnotherBoxIsNotRendered)
{
  const CameraIntrinsics K;
  const TriangleMesh front = makeBox(Eigen::Vector3d(0.3, 0.3, 0.3));
  const TriangleMesh back = makeBox(Eigen::Vector3d(0.2, 0.2, 0.2));
  Eigen::Isometry3f T_front = Eigen::Isometry3f::Identity(), T_back = Eigen::Isometry3f::Identity();
  T_front.translation() = Eigen::Vector3f(0.f, 0.f, 1.0f);
  T_back.translation() = Eigen::Vector3f(0.02f, -0.01f, 2.0f);

  auto count_tags = [&](const TriangleScene& scene) {
    DepthImage depth;
    renderDepth(scene, K, Eigen::Isometry3d::Identity(), true, depth);
    std::map<int, int> counts;
    for (std::size_t k = 0; k < depth.triangle.size(); ++k)
      if (depth.triangle[k] >= 0)
        ++counts[scene.tag[depth.triangle[k]]];
    return counts;
  };

  // Alone, the back box is seen.
  TriangleScene back_only;
  back_only.add(back, T_back, 2);
  EXPECT_GT(count_tags(back_only)[2], 500);

  // Behind the front box it is not, whichever is drawn first.
  for (bool front_first : {true, false})
  {
    SCOPED_TRACE(front_first ? "front box drawn first" : "back box drawn first");
    TriangleScene scene;
    if (front_first)
      scene.add(front, T_front, 1);
    scene.add(back, T_back, 2);
    if (!front_first)
      scene.add(front, T_front, 1);
    auto counts = count_tags(scene);
    EXPECT_GT(counts[1], 500);
    EXPECT_EQ(counts[2], 0);
  }
}

TEST(Visibility, PartlyHiddenBoxIsSeenOnlyAroundTheOccluder)
{
  const CameraIntrinsics K;
  // A large box at 3 m, a small one at 1 m in front of its centre.
  TriangleScene scene;
  Eigen::Isometry3f T_back = Eigen::Isometry3f::Identity(), T_front = Eigen::Isometry3f::Identity();
  T_back.translation() = Eigen::Vector3f(0.f, 0.f, 3.5f);
  T_front.translation() = Eigen::Vector3f(0.f, 0.f, 1.1f);
  scene.add(makeBox(Eigen::Vector3d(1.0, 1.0, 1.0)), T_back, 2);
  scene.add(makeBox(Eigen::Vector3d(0.2, 0.2, 0.2)), T_front, 1);
  DepthImage depth;
  renderDepth(scene, K, Eigen::Isometry3d::Identity(), true, depth);
  int front = 0, back = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * K.width + u;
      const Eigen::Vector3d d = pixelRay(K, u, v);
      const bool in_front_face = std::abs(d.x()) * 1.0 < 0.1 - 1e-3 && std::abs(d.y()) * 1.0 < 0.1 - 1e-3;
      const bool in_back_face = std::abs(d.x()) * 3.0 < 0.5 - 1e-2 && std::abs(d.y()) * 3.0 < 0.5 - 1e-2;
      const int tri = depth.triangle[k];
      if (in_front_face)
      {
        ASSERT_GE(tri, 0);
        EXPECT_EQ(scene.tag[tri], 1);
        EXPECT_NEAR(depth.depth_m[k], 1.0, kDepthTolM);
      }
      else if (in_back_face && (std::abs(d.x()) > 0.1 / 1.0 + 1e-2 || std::abs(d.y()) > 0.1 / 1.0 + 1e-2))
      {
        ASSERT_GE(tri, 0);
        EXPECT_EQ(scene.tag[tri], 2);
        EXPECT_NEAR(depth.depth_m[k], 3.0, kDepthTolM);
      }
      if (tri >= 0)
        (scene.tag[tri] == 1 ? front : back) += 1;
    }
  // Silhouettes: the front face spans 0.2 * fx pixels a side, the back face 1.0 / 3 * fx.
  const double front_px = std::pow(0.2 * K.fx, 2.0), back_px = std::pow(1.0 / 3.0 * K.fx, 2.0) - front_px;
  EXPECT_NEAR(front, front_px, 150.0);
  EXPECT_NEAR(back, back_px, 400.0);
}

TEST(Visibility, CameraInsideAClosedBoxSeesNothing)
{
  // Every face of the box points away from a camera at its centre: all are back faces.
  const std::string urdf = robot(boxLink("base_link", Eigen::Vector3d(2.0, 2.0, 2.0)));
  const auto model = RobotModel::fromUrdfString(urdf);
  const PosedRobot posed = model->forwardKinematics({});
  VirtualSensor sensor(*model, CameraIntrinsics(), VirtualSensorSettings());
  VirtualScan scan;
  const Eigen::Isometry3d T_base_camera = lookAt(Eigen::Vector3d(0.1, 0.05, 0.0), Eigen::Vector3d(1.0, 0.3, 0.2));
  sensor.scan(posed, T_base_camera, scan);
  EXPECT_EQ(scan.points.size(), 0u);
  EXPECT_EQ(scan.link_index.size(), 0u);

  // The walls are there: without culling they fill the view.
  TriangleScene scene;
  scene.addRobot(*model, posed);
  DepthImage depth;
  const CameraIntrinsics K = CameraIntrinsics().scaled(0.5);
  renderDepth(scene, K, T_base_camera, false, depth);
  int hits = 0;
  for (auto t : depth.triangle)
    hits += t >= 0;
  EXPECT_EQ(hits, K.width * K.height);
}

TEST(Visibility, VirtualScanDoesNotSeeALinkHiddenBehindAnother)
{
  // link_front: a 0.5 m cube at the base origin; link_hidden: a 0.3 m cube 1 m further along +x.
  const std::string urdf =
      robot(boxLink("base_link", Eigen::Vector3d(0.5, 0.5, 0.5)) + boxLink("link_hidden", Eigen::Vector3d(0.3, 0.3, 0.3)) +
            fixedJoint("base_link", "link_hidden", Eigen::Vector3d(1.0, 0.0, 0.0)));
  const auto model = RobotModel::fromUrdfString(urdf);
  const int front_index = model->linkIndex("base_link");
  const int hidden_index = model->linkIndex("link_hidden");
  ASSERT_GE(front_index, 0);
  ASSERT_GE(hidden_index, 0);
  const PosedRobot posed = model->forwardKinematics({});
  VirtualSensorSettings settings;
  settings.resolution_fraction = 1.0;
  VirtualSensor sensor(*model, CameraIntrinsics(), settings);

  auto count_links = [&](const Eigen::Isometry3d& T_base_camera) {
    VirtualScan scan;
    sensor.scan(posed, T_base_camera, scan);
    EXPECT_EQ(scan.link_index.size(), scan.points.size());
    std::map<int, int> counts;
    for (int li : scan.link_index)
      ++counts[li];
    return counts;
  };

  // From -x, looking along +x (slightly off-axis): the front cube hides the other one completely.
  auto from_front = count_links(lookAt(Eigen::Vector3d(-2.0, 0.05, 0.03), Eigen::Vector3d(1.0, 0.0, 0.0)));
  EXPECT_GT(from_front[front_index], 1000);
  EXPECT_EQ(from_front[hidden_index], 0);

  // From +x the hidden cube is in front and seen; the other peeks out around it.
  auto from_back = count_links(lookAt(Eigen::Vector3d(3.0, 0.05, 0.03), Eigen::Vector3d(0.0, 0.0, 0.0)));
  EXPECT_GT(from_back[hidden_index], 1000);
  EXPECT_GT(from_back[front_index], 0);
}

TEST(Visibility, VisibleScanOfABoxHasOnlyFacesTowardsTheCamera)
{
  const Eigen::Vector3d size(0.4, 0.3, 0.5);
  const auto model = RobotModel::fromUrdfString(robot(boxLink("base_link", size)));
  const PosedRobot posed = model->forwardKinematics({});
  const Box box{Eigen::Isometry3d::Identity(), 0.5 * size};
  VirtualSensor sensor(*model, CameraIntrinsics(), VirtualSensorSettings());

  struct View
  {
    Eigen::Vector3d eye;
    std::set<int> faces;  // expected visible faces: 0..5 = +x, -x, +y, -y, +z, -z
  };
  const std::vector<View> views = {
      {Eigen::Vector3d(1.6, 1.1, 0.9), {0, 2, 4}},    // a corner view: +x, +y, +z
      {Eigen::Vector3d(-1.5, 1.2, -1.0), {1, 2, 5}},  // -x, +y, -z
      {Eigen::Vector3d(2.0, 0.0, 0.0), {0}},          // head-on along -x: the +x face only
  };
  for (const auto& view : views)
  {
    SCOPED_TRACE("eye " + vec3(view.eye));
    const Eigen::Isometry3d T_base_camera = lookAt(view.eye, Eigen::Vector3d::Zero());
    VirtualScan scan;
    sensor.scan(posed, T_base_camera, scan);
    ASSERT_GT(scan.points.size(), 500u);
    std::map<int, int> per_face;
    for (const auto& pt : scan.points)
    {
      const Eigen::Vector3d p = position(pt);
      const int face = box.faceOfNormal(normalOf(pt));
      ASSERT_GE(face, 0) << "normal " << vec3(normalOf(pt)) << " is not a face normal of the box";
      // The normal is the outward normal of the face the point lies on ...
      EXPECT_TRUE(box.onFace(p, face, kSurfaceTolM)) << "point " << vec3(p) << " not on face " << face;
      // ... and that face points towards the camera.
      EXPECT_GT(box.faceNormal(face).dot(view.eye - p), 0.0);
      ++per_face[face];
    }
    std::set<int> seen;
    for (const auto& f : per_face)
      if (f.second > 20)  // ignore a few edge pixels
        seen.insert(f.first);
    EXPECT_EQ(seen, view.faces);
  }
}

// ---- Visible scan: points, normals, link indices --------------------------------------------------------

namespace
{
// A two-link robot: a base block and an arm block on a revolute joint, with an offset, turned visual.
const char* kTwoLinkUrdf = R"(<?xml version="1.0"?>
<robot name="two_links">
  <link name="base_link">
    <visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><box size="0.3 0.3 0.2"/></geometry></visual>
  </link>
  <link name="arm">
    <visual><origin xyz="0.25 0 0" rpy="0 0 0.4"/><geometry><box size="0.3 0.1 0.12"/></geometry></visual>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/><child link="arm"/>
    <origin xyz="0 0 0.45" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
</robot>)";

const double kJoint1 = -0.6;

/// The two blocks of kTwoLinkUrdf at joint_1 = kJoint1, computed here from the URDF numbers.
std::map<std::string, Box> twoLinkBoxes()
{
  std::map<std::string, Box> boxes;
  boxes["base_link"] = Box{translation(0.0, 0.0, 0.1), Eigen::Vector3d(0.15, 0.15, 0.1)};
  Eigen::Isometry3d T_base_arm = translation(0.0, 0.0, 0.45);
  T_base_arm.rotate(Eigen::AngleAxisd(kJoint1, Eigen::Vector3d::UnitY()));
  Eigen::Isometry3d T_arm_visual = translation(0.25, 0.0, 0.0);
  T_arm_visual.rotate(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()));
  boxes["arm"] = Box{T_base_arm * T_arm_visual, Eigen::Vector3d(0.15, 0.05, 0.06)};
  return boxes;
}
}  // namespace

TEST(VisibleScan, PointsLieOnTheSurfaceWithFaceNormalsAndLinkIndices)
{
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  const PosedRobot posed = model->forwardKinematics({{"joint_1", kJoint1}});
  const auto boxes = twoLinkBoxes();
  std::map<int, const Box*> box_of_link;
  for (const auto& b : boxes)
  {
    const int li = model->linkIndex(b.first);
    ASSERT_GE(li, 0);
    box_of_link[li] = &b.second;
  }
  VirtualSensorSettings settings;
  settings.resolution_fraction = 1.0;
  VirtualSensor sensor(*model, CameraIntrinsics(), settings);

  for (const Eigen::Vector3d& eye : {Eigen::Vector3d(1.3, 0.9, 0.8), Eigen::Vector3d(-0.7, -1.1, 1.2)})
  {
    SCOPED_TRACE("eye " + vec3(eye));
    const Eigen::Isometry3d T_base_camera = lookAt(eye, Eigen::Vector3d(0.1, 0.0, 0.3));
    VirtualScan scan;
    sensor.scan(posed, T_base_camera, scan);
    ASSERT_EQ(scan.link_index.size(), scan.points.size());
    ASSERT_GT(scan.points.size(), 2000u);
    EXPECT_EQ(scan.points.height, 1u);
    EXPECT_EQ(scan.points.width, scan.points.size());
    std::map<int, int> per_link;
    for (std::size_t i = 0; i < scan.points.size(); ++i)
    {
      const auto& pt = scan.points[i];
      const int li = scan.link_index[i];
      ASSERT_TRUE(box_of_link.count(li)) << "unknown link index " << li;
      const Box& box = *box_of_link.at(li);
      const Eigen::Vector3d p = position(pt), n = normalOf(pt);
      ASSERT_TRUE(p.allFinite());
      EXPECT_NEAR(n.norm(), 1.0, 1e-5);
      // On the surface of its own link's block.
      EXPECT_LT(std::abs(box.surfaceDistance(p)), kSurfaceTolM) << "point " << vec3(p) << " link " << li;
      // The normal is the outward normal of a face through the point, facing the camera.
      const int face = box.faceOfNormal(n);
      ASSERT_GE(face, 0) << "normal " << vec3(n);
      EXPECT_TRUE(box.onFace(p, face, kSurfaceTolM));
      EXPECT_GT(n.dot(eye - p), 0.0);
      ++per_link[li];
    }
    EXPECT_GT(per_link[model->linkIndex("base_link")], 200);
    EXPECT_GT(per_link[model->linkIndex("arm")], 200);
  }
}

TEST(VisibleScan, PointsLieOnThePixelRays)
{
  // Every point, moved into the camera frame, projects onto a pixel centre of the render resolution.
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  const PosedRobot posed = model->forwardKinematics({{"joint_1", kJoint1}});
  VirtualSensorSettings settings;
  settings.resolution_fraction = 0.5;
  const CameraIntrinsics K;
  const CameraIntrinsics R = K.scaled(settings.resolution_fraction);
  VirtualSensor sensor(*model, K, settings);
  EXPECT_EQ(sensor.intrinsics().width, K.width);
  const Eigen::Isometry3d T_base_camera = lookAt(Eigen::Vector3d(1.2, -0.8, 0.9), Eigen::Vector3d(0.1, 0.0, 0.3));
  VirtualScan scan;
  sensor.scan(posed, T_base_camera, scan);
  ASSERT_GT(scan.points.size(), 500u);
  std::set<std::pair<int, int>> pixels;
  for (const auto& pt : scan.points)
  {
    const Eigen::Vector3d q = T_base_camera.inverse() * position(pt);
    ASSERT_GT(q.z(), 0.0);
    const double u = R.fx * q.x() / q.z() + R.cx, v = R.fy * q.y() / q.z() + R.cy;
    EXPECT_NEAR(u, std::round(u), 1e-2);
    EXPECT_NEAR(v, std::round(v), 1e-2);
    EXPECT_TRUE(pixels.insert({static_cast<int>(std::lround(u)), static_cast<int>(std::lround(v))}).second)
        << "two points in one pixel";
  }
}

TEST(VisibleScan, ResolutionFractionScalesThePointCount)
{
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  const PosedRobot posed = model->forwardKinematics({{"joint_1", kJoint1}});
  const Eigen::Isometry3d T_base_camera = lookAt(Eigen::Vector3d(1.3, 0.9, 0.8), Eigen::Vector3d(0.1, 0.0, 0.3));
  std::map<double, std::size_t> counts;
  for (double fraction : {1.0, 0.5})
  {
    VirtualSensorSettings settings;
    settings.resolution_fraction = fraction;
    settings.min_pixel_rad = 0.0;  // the fraction alone
    VirtualSensor sensor(*model, CameraIntrinsics(), settings);
    VirtualScan scan;
    sensor.scan(posed, T_base_camera, scan);
    counts[fraction] = scan.points.size();
  }
  ASSERT_GT(counts[0.5], 0u);
  const double ratio = static_cast<double>(counts[1.0]) / static_cast<double>(counts[0.5]);
  EXPECT_NEAR(ratio, 4.0, 0.4);
}

TEST(VisibleScan, AFineCameraIsRenderedAtTheCoarsestPixelsAllowed)
{
  // A 1280 x 720 camera (fx 912 px) at half its resolution would have pixels of 2.2 mrad; with pixels of at least
  // 5 mrad it is rendered at 0.22 of its resolution, and every point lies on a ray of that camera's pixels.
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  const PosedRobot posed = model->forwardKinematics({{"joint_1", kJoint1}});
  const Eigen::Isometry3d T_base_camera = lookAt(Eigen::Vector3d(1.2, -0.8, 0.9), Eigen::Vector3d(0.1, 0.0, 0.3));
  CameraIntrinsics K;
  K.width = 1280, K.height = 720, K.fx = 912.0, K.fy = 911.0, K.cx = 640.5, K.cy = 362.0;
  std::map<double, std::size_t> counts;
  for (double min_pixel_rad : {0.0, 0.005})
  {
    VirtualSensorSettings settings;
    settings.resolution_fraction = 0.5;
    settings.min_pixel_rad = min_pixel_rad;
    const CameraIntrinsics R = K.scaled(0.5).withPixelsOf(min_pixel_rad > 0.0 ? min_pixel_rad : 1e-9);
    VirtualSensor sensor(*model, K, settings);
    VirtualScan scan;
    sensor.scan(posed, T_base_camera, scan);
    ASSERT_GT(scan.points.size(), 200u);
    for (const auto& pt : scan.points)
    {
      const Eigen::Vector3d q = T_base_camera.inverse() * position(pt);
      const double u = R.fx * q.x() / q.z() + R.cx, v = R.fy * q.y() / q.z() + R.cy;
      ASSERT_NEAR(u, std::round(u), 1e-2) << "min_pixel_rad " << min_pixel_rad;
      ASSERT_NEAR(v, std::round(v), 1e-2) << "min_pixel_rad " << min_pixel_rad;
    }
    counts[min_pixel_rad] = scan.points.size();
  }
  const double fraction = 1.0 / (0.5 * 912.0 * 0.005);
  const double ratio = static_cast<double>(counts[0.005]) / static_cast<double>(counts[0.0]);
  EXPECT_NEAR(ratio, fraction * fraction, 0.2 * fraction * fraction);
}

TEST(CameraIntrinsics, WithPixelsOfCoarsensOnlyFinerCameras)
{
  const CameraIntrinsics kinect;  // fx 365.5 px: 2.7 mrad pixels
  const CameraIntrinsics eighth = kinect.scaled(0.125);
  const CameraIntrinsics bounded = kinect.withPixelsOf(1.0 / (0.125 * 365.5));
  EXPECT_EQ(bounded.width, eighth.width);
  EXPECT_EQ(bounded.height, eighth.height);
  EXPECT_DOUBLE_EQ(bounded.fx, eighth.fx);
  EXPECT_DOUBLE_EQ(bounded.cy, eighth.cy);
  // Coarser than asked already: as it is.
  const CameraIntrinsics same = kinect.withPixelsOf(0.001);
  EXPECT_EQ(same.width, kinect.width);
  EXPECT_DOUBLE_EQ(same.fx, kinect.fx);
  // A finer camera gets pixels of about the angle asked, and keeps its field of view.
  CameraIntrinsics hd;
  hd.width = 1280, hd.height = 720, hd.fx = 912.0, hd.fy = 911.0, hd.cx = 640.5, hd.cy = 362.0;
  const CameraIntrinsics low = hd.withPixelsOf(0.02);
  EXPECT_NEAR(1.0 / low.fx, 0.02, 0.001);
  EXPECT_NEAR(static_cast<double>(low.width) / low.fx, 1280.0 / 912.0, 0.02);
  EXPECT_NEAR(static_cast<double>(low.height) / low.fy, 720.0 / 911.0, 0.02);
}

TEST(VisibleScan, RepeatedScansAreIdenticalAndFollowTheJoints)
{
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  VirtualSensor sensor(*model, CameraIntrinsics(), VirtualSensorSettings());
  const Eigen::Isometry3d T_base_camera = lookAt(Eigen::Vector3d(1.3, 0.9, 0.8), Eigen::Vector3d(0.1, 0.0, 0.3));
  const PosedRobot a = model->forwardKinematics({{"joint_1", kJoint1}});
  const PosedRobot b = model->forwardKinematics({{"joint_1", 0.5}});
  VirtualScan first, other, again;
  sensor.scan(a, T_base_camera, first);
  sensor.scan(b, T_base_camera, other);
  sensor.scan(a, T_base_camera, again);
  ASSERT_EQ(first.points.size(), again.points.size());
  for (std::size_t i = 0; i < first.points.size(); ++i)
  {
    ASSERT_TRUE(sameBits(first.points[i].x, again.points[i].x));
    ASSERT_TRUE(sameBits(first.points[i].y, again.points[i].y));
    ASSERT_TRUE(sameBits(first.points[i].z, again.points[i].z));
    ASSERT_EQ(first.link_index[i], again.link_index[i]);
  }
  // At the other joint angle the arm has moved: its points are not on the first pose's arm block.
  const Box arm_a = twoLinkBoxes().at("arm");
  const int arm = model->linkIndex("arm");
  int arm_points = 0, on_old_block = 0;
  for (std::size_t i = 0; i < other.points.size(); ++i)
    if (other.link_index[i] == arm)
    {
      ++arm_points;
      on_old_block += std::abs(arm_a.surfaceDistance(position(other.points[i]))) < kSurfaceTolM;
    }
  EXPECT_GT(arm_points, 100);
  EXPECT_LT(on_old_block, arm_points / 10);
}

// ---- Surface mode ---------------------------------------------------------------------------------------

namespace
{
VirtualSensorSettings surfaceSettings(double density_per_m2, int points, unsigned seed)
{
  VirtualSensorSettings s;
  s.mode = VirtualScanMode::Surface;
  s.surface_density_per_m2 = density_per_m2;
  s.surface_points = points;
  s.surface_seed = seed;
  return s;
}
}  // namespace

TEST(SurfaceScan, PointCountIsExact)
{
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  const PosedRobot posed = model->forwardKinematics({{"joint_1", kJoint1}});
  for (int n : {1, 1234, 20000})
  {
    VirtualSensor sensor(*model, CameraIntrinsics(), surfaceSettings(0.0, n, 42));
    VirtualScan scan;
    sensor.scan(posed, Eigen::Isometry3d::Identity(), scan);
    EXPECT_EQ(scan.points.size(), static_cast<std::size_t>(n));
    EXPECT_EQ(scan.link_index.size(), static_cast<std::size_t>(n));
    EXPECT_EQ(scan.points.width, static_cast<std::uint32_t>(n));
  }
}

TEST(SurfaceScan, DensityPerUnitAreaMatchesTheRequest)
{
  // Two blocks of very different size; areas computed here from the URDF numbers.
  const Eigen::Vector3d big(0.2, 0.3, 0.5), small(0.1, 0.1, 0.1);
  const std::string urdf = robot(boxLink("base_link", big) + boxLink("small", small) +
                                 fixedJoint("base_link", "small", Eigen::Vector3d(0.0, 0.0, 0.6)));
  const auto model = RobotModel::fromUrdfString(urdf);
  const PosedRobot posed = model->forwardKinematics({});
  const std::map<int, Box> boxes = {{model->linkIndex("base_link"), Box{Eigen::Isometry3d::Identity(), 0.5 * big}},
                                    {model->linkIndex("small"), Box{translation(0.0, 0.0, 0.6), 0.5 * small}}};
  double total_area = 0.0;
  for (const auto& b : boxes)
    for (int f = 0; f < 6; ++f)
      total_area += b.second.faceArea(f);

  const double density = 200000.0;  // per m^2
  VirtualSensor sensor(*model, CameraIntrinsics(), surfaceSettings(density, 5, 3));
  VirtualScan scan;
  sensor.scan(posed, Eigen::Isometry3d::Identity(), scan);
  ASSERT_EQ(scan.link_index.size(), scan.points.size());
  // The whole: the count follows the density, not surface_points.
  EXPECT_NEAR(static_cast<double>(scan.points.size()) / total_area, density, 0.01 * density);

  // Every face of every block gets its share of the area.
  std::map<std::pair<int, int>, int> per_face;
  std::map<int, int> per_link;
  std::size_t off_face = 0;  // points not on the face their normal names
  for (std::size_t i = 0; i < scan.points.size(); ++i)
  {
    const int li = scan.link_index[i];
    ASSERT_TRUE(boxes.count(li));
    const Box& box = boxes.at(li);
    const Eigen::Vector3d p = position(scan.points[i]);
    const int face = box.faceOfNormal(normalOf(scan.points[i]));
    ASSERT_GE(face, 0);
    off_face += !box.onFace(p, face, 1e-5);
    ++per_face[std::make_pair(li, face)];
    ++per_link[li];
  }
  EXPECT_EQ(off_face, 0u);
  for (const auto& b : boxes)
  {
    double link_area = 0.0;
    for (int f = 0; f < 6; ++f)
    {
      SCOPED_TRACE("link " + std::to_string(b.first) + " face " + std::to_string(f));
      const double area = b.second.faceArea(f);
      link_area += area;
      EXPECT_NEAR(per_face[std::make_pair(b.first, f)] / area, density, 0.1 * density);
    }
    EXPECT_NEAR(per_link[b.first] / link_area, density, 0.1 * density);
  }
}

TEST(SurfaceScan, SamplesAreUniformWithinAFace)
{
  // The quadrants of a face each get a quarter of its points (each straddles both of the face's triangles).
  const Eigen::Vector3d size(0.2, 0.3, 0.5);
  const auto model = RobotModel::fromUrdfString(robot(boxLink("base_link", size)));
  const PosedRobot posed = model->forwardKinematics({});
  const Box box{Eigen::Isometry3d::Identity(), 0.5 * size};
  VirtualSensor sensor(*model, CameraIntrinsics(), surfaceSettings(100000.0, 0, 9));
  VirtualScan scan;
  sensor.scan(posed, Eigen::Isometry3d::Identity(), scan);
  for (int face : {0, 1})  // the +x and -x faces, 0.3 x 0.5 m
  {
    SCOPED_TRACE("face " + std::to_string(face));
    int quadrant[4] = {0, 0, 0, 0};
    int ring[2] = {0, 0};  // inner half of the area vs outer half
    for (const auto& pt : scan.points)
    {
      if (box.faceOfNormal(normalOf(pt)) != face)
        continue;
      const Eigen::Vector3d q = position(pt);
      ++quadrant[(q.y() > 0.0 ? 1 : 0) + (q.z() > 0.0 ? 2 : 0)];
      const double s = 1.0 / std::sqrt(2.0);  // a centred rectangle of half the area
      ++ring[(std::abs(q.y()) < s * box.half.y() && std::abs(q.z()) < s * box.half.z()) ? 0 : 1];
    }
    const double expected = 0.25 * 100000.0 * box.faceArea(face);
    for (int k = 0; k < 4; ++k)
      EXPECT_NEAR(quadrant[k], expected, 0.1 * expected) << "quadrant " << k;
    EXPECT_NEAR(ring[0], ring[1], 0.1 * ring[1]);
  }
}

TEST(SurfaceScan, FollowsThePosedLinks)
{
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  const PosedRobot posed = model->forwardKinematics({{"joint_1", kJoint1}});
  const auto boxes = twoLinkBoxes();
  VirtualSensor sensor(*model, CameraIntrinsics(), surfaceSettings(0.0, 5000, 1));
  VirtualScan scan;
  sensor.scan(posed, lookAt(Eigen::Vector3d(2, 0, 0), Eigen::Vector3d::Zero()), scan);
  ASSERT_EQ(scan.points.size(), 5000u);
  std::map<int, int> per_link;
  std::size_t off_surface = 0, off_face = 0;
  for (std::size_t i = 0; i < scan.points.size(); ++i)
  {
    const int li = scan.link_index[i];
    const std::string& name = model->linkNames().at(static_cast<std::size_t>(li));
    ASSERT_TRUE(boxes.count(name));
    const Box& box = boxes.at(name);
    const Eigen::Vector3d p = position(scan.points[i]);
    off_surface += !(std::abs(box.surfaceDistance(p)) < 1e-5);
    const int face = box.faceOfNormal(normalOf(scan.points[i]));
    ASSERT_GE(face, 0);
    off_face += !box.onFace(p, face, 1e-5);
    ++per_link[li];
  }
  EXPECT_EQ(off_surface, 0u);
  EXPECT_EQ(off_face, 0u);
  // Both links are sampled in proportion to their areas (0.42 and 0.156 m^2).
  const double base_area = 2 * (0.3 * 0.3 + 0.3 * 0.2 + 0.3 * 0.2), arm_area = 2 * (0.3 * 0.1 + 0.3 * 0.12 + 0.1 * 0.12);
  const double base_share = base_area / (base_area + arm_area);
  EXPECT_NEAR(per_link[model->linkIndex("base_link")] / 5000.0, base_share, 0.03);
}

TEST(SurfaceScan, DeterministicForASeedDifferentForAnother)
{
  const auto model = RobotModel::fromUrdfString(kTwoLinkUrdf);
  const PosedRobot posed = model->forwardKinematics({{"joint_1", kJoint1}});
  auto run = [&](unsigned seed) {
    VirtualSensor sensor(*model, CameraIntrinsics(), surfaceSettings(0.0, 3000, seed));
    VirtualScan scan;
    sensor.scan(posed, Eigen::Isometry3d::Identity(), scan);
    return scan;
  };
  const VirtualScan a = run(42), b = run(42), c = run(43);
  ASSERT_EQ(a.points.size(), 3000u);
  ASSERT_EQ(b.points.size(), a.points.size());
  ASSERT_EQ(c.points.size(), a.points.size());
  int differing = 0;
  for (std::size_t i = 0; i < a.points.size(); ++i)
  {
    const auto &p = a.points[i], &q = b.points[i], &r = c.points[i];
    ASSERT_TRUE(sameBits(p.x, q.x) && sameBits(p.y, q.y) && sameBits(p.z, q.z));
    ASSERT_TRUE(sameBits(p.normal_x, q.normal_x) && sameBits(p.normal_y, q.normal_y) && sameBits(p.normal_z, q.normal_z));
    ASSERT_EQ(a.link_index[i], b.link_index[i]);
    differing += !(sameBits(p.x, r.x) && sameBits(p.y, r.y) && sameBits(p.z, r.z));
  }
  EXPECT_GT(differing, 2900);

  // The same sensor scanned twice gives the same samples too.
  VirtualSensor sensor(*model, CameraIntrinsics(), surfaceSettings(0.0, 3000, 42));
  VirtualScan first, second;
  sensor.scan(posed, Eigen::Isometry3d::Identity(), first);
  sensor.scan(posed, Eigen::Isometry3d::Identity(), second);
  ASSERT_EQ(first.points.size(), second.points.size());
  ASSERT_EQ(first.points.size(), a.points.size());
  for (std::size_t i = 0; i < first.points.size(); ++i)
  {
    const auto &p = first.points[i], &q = second.points[i], &r = a.points[i];
    ASSERT_TRUE(sameBits(p.x, q.x) && sameBits(p.y, q.y) && sameBits(p.z, q.z));
    ASSERT_TRUE(sameBits(p.x, r.x) && sameBits(p.y, r.y) && sameBits(p.z, r.z));
  }
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
