#include "virtual_sensor_calibration/core/virtual_sensor.h"
#include "virtual_sensor_calibration/core/common.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace virtual_sensor_calibration
{
namespace
{
constexpr float kNearPlaneM = 0.05f;
// A render takes a second thread only with at least this many triangles for each.
constexpr std::size_t kTrianglesPerThread = 8192;

// The first and the last of n pixels whose centre is at or after `lo`, at or before `hi`: ceil(lo) clamped to
// [0, n], floor(hi) clamped to [-1, n - 1] (an empty range when the box misses the image).
int firstPixel(float lo, int n)
{
  if (!(lo > 0.0f))
    return 0;
  if (!(lo < static_cast<float>(n)))
    return n;
  const int i = static_cast<int>(lo);
  return static_cast<float>(i) < lo ? i + 1 : i;
}
int lastPixel(float hi, int n)
{
  if (!(hi < static_cast<float>(n - 1)))
    return n - 1;
  if (hi < 0.0f)
    return -1;
  return static_cast<int>(hi);
}
}  // namespace

CameraIntrinsics CameraIntrinsics::scaled(double fraction) const
{
  CameraIntrinsics c = *this;
  fraction = std::min(1.0, std::max(fraction, 1e-3));
  c.width = std::max(1, static_cast<int>(std::lround(width * fraction)));
  c.height = std::max(1, static_cast<int>(std::lround(height * fraction)));
  const double sx = static_cast<double>(c.width) / width, sy = static_cast<double>(c.height) / height;
  c.fx = fx * sx;
  c.fy = fy * sy;
  c.cx = (cx + 0.5) * sx - 0.5;
  c.cy = (cy + 0.5) * sy - 0.5;
  return c;
}

CameraIntrinsics CameraIntrinsics::strided(int stride) const
{
  stride = std::max(1, stride);
  CameraIntrinsics c = *this;
  c.width = (width + stride - 1) / stride;
  c.height = (height + stride - 1) / stride;
  c.fx = fx / stride;
  c.fy = fy / stride;
  c.cx = cx / stride;
  c.cy = cy / stride;
  return c;
}

CameraIntrinsics CameraIntrinsics::withPixelsOf(double pixel_rad) const
{
  return scaled(std::min(1.0, 1.0 / (std::max(fx, fy) * pixel_rad)));
}

CameraIntrinsics CameraIntrinsics::window(int u0, int v0, int window_width, int window_height) const
{
  CameraIntrinsics c = *this;
  c.width = std::max(1, window_width);
  c.height = std::max(1, window_height);
  c.cx = cx - u0;
  c.cy = cy - v0;
  return c;
}

void TriangleScene::clear()
{
  vertices.clear();
  corners.clear();
  normal.clear();
  tag.clear();
}

void TriangleScene::add(const TriangleMesh& mesh, const Eigen::Isometry3f& T_base_mesh, int triangle_tag)
{
  // Room for every triangle (degenerate ones are dropped at the end); a scene of several meshes grows geometrically.
  const std::size_t first = size();
  const std::size_t n = first + mesh.triangles.size();
  const std::size_t vertex_count = vertices.size() + mesh.vertices.size();
  reserve(tag.capacity() < n ? std::max(n, 2 * tag.capacity()) : 0,
          vertices.capacity() < vertex_count ? std::max(vertex_count, 2 * vertices.capacity()) : 0);
  corners.resize(n);
  normal.resize(n);
  tag.resize(n, triangle_tag);
  // Each vertex moved once (a closed mesh has about half as many vertices as triangles, each triangle three corners).
  const std::uint32_t offset = static_cast<std::uint32_t>(vertices.size());
  for (const auto& v : mesh.vertices)
    vertices.push_back(T_base_mesh * v);
  std::size_t kept = first;
  for (const auto& t : mesh.triangles)
  {
    const Eigen::Vector3f& a = vertices[offset + t[0]];
    const Eigen::Vector3f& b = vertices[offset + t[1]];
    const Eigen::Vector3f& c = vertices[offset + t[2]];
    const Eigen::Vector3f n_raw = (b - a).cross(c - a);
    const float len = n_raw.norm();
    if (!(len > 1e-12f))
      continue;  // degenerate
    corners[kept] = {offset + t[0], offset + t[1], offset + t[2]};
    normal[kept] = n_raw / len;
    ++kept;
  }
  corners.resize(kept);
  normal.resize(kept);
  tag.resize(kept);
}

void TriangleScene::reserve(std::size_t triangles, std::size_t vertex_count)
{
  vertices.reserve(vertex_count);
  corners.reserve(triangles);
  normal.reserve(triangles);
  tag.reserve(triangles);
}

void TriangleScene::addRobot(const RobotModel& model, const PosedRobot& posed, MeshDetail detail)
{
  const auto& geometry = model.geometry();
  auto meshOf = [detail](const LinkGeometry& lg) {
    if (detail == MeshDetail::Coarse && !lg.coarse_mesh.empty())
      return &lg.coarse_mesh;
    if (detail == MeshDetail::Scan && !lg.scan_mesh.empty())
      return &lg.scan_mesh;
    return &lg.mesh;
  };
  std::size_t triangles = size(), vertex_count = vertices.size();
  for (const LinkGeometry& lg : geometry)
  {
    triangles += meshOf(lg)->triangles.size();
    vertex_count += meshOf(lg)->vertices.size();
  }
  reserve(triangles, vertex_count);
  for (std::size_t g = 0; g < geometry.size(); ++g)
    add(*meshOf(geometry[g]), posed.T_base_geometry[g], geometry[g].link_index);
}

namespace
{
// The triangles [begin, end) of a scene rasterized into a z-buffer of inverse depths (0: no hit) and the triangle
// hit per pixel: the nearest wins, the earlier one of equal depth.
struct RasterSetup
{
  int W, H;
  Eigen::Matrix3f R;
  Eigen::Vector3f t, camera_base;
  float fx, fy, cx, cy;
  std::vector<float> ray_x, ray_y;  ///< each column's and row's ray coordinate, x = (u - cx) / fx
  const Eigen::Vector3f* vertex_camera;  ///< the scene's vertices in the camera frame
  const Eigen::Vector2f* vertex_pixel;  ///< and their pixel coordinates, where in front of the near plane
};

void rasterize(const TriangleScene& scene, std::size_t begin, std::size_t end, const RasterSetup& rs,
               bool cull_back_faces, float* inv_depth, std::int32_t* triangle)
{
  const int W = rs.W, H = rs.H;
  const Eigen::Matrix3f& R = rs.R;
  const float fx = rs.fx, fy = rs.fy, cx = rs.cx, cy = rs.cy;
  const std::vector<float>& ray_x = rs.ray_x;
  const std::vector<float>& ray_y = rs.ray_y;
  const Eigen::Vector3f& camera_base = rs.camera_base;
  // Back faces are told in the base frame first: about half the triangles.
  for (std::size_t i = begin; i < end; ++i)
  {
    const std::array<std::uint32_t, 3>& c = scene.corners[i];
    if (cull_back_faces && scene.normal[i].dot(scene.vertices[c[0]] - camera_base) > 1e-5f)
      continue;
    const Eigen::Vector3f p[3] = {rs.vertex_camera[c[0]], rs.vertex_camera[c[1]], rs.vertex_camera[c[2]]};
    // Screen box of the part in front of the near plane (clip the polygon against z = near). It is told before the
    // plane's test: at a low resolution most triangles cover no pixel centre.
    float umin = std::numeric_limits<float>::max(), umax = -umin, vmin = umin, vmax = -umin;
    auto extendPixel = [&](float u, float v) {
      umin = std::min(umin, u);
      umax = std::max(umax, u);
      vmin = std::min(vmin, v);
      vmax = std::max(vmax, v);
    };
    if (p[0].z() >= kNearPlaneM && p[1].z() >= kNearPlaneM && p[2].z() >= kNearPlaneM)
      for (int k = 0; k < 3; ++k)
      {
        const Eigen::Vector2f& px = rs.vertex_pixel[c[static_cast<std::size_t>(k)]];
        extendPixel(px.x(), px.y());
      }
    else
      for (int k = 0; k < 3; ++k)
      {
        const Eigen::Vector3f& a = p[k];
        const Eigen::Vector3f& b = p[(k + 1) % 3];
        if (a.z() >= kNearPlaneM)
        {
          const Eigen::Vector2f& px = rs.vertex_pixel[c[static_cast<std::size_t>(k)]];
          extendPixel(px.x(), px.y());
        }
        if ((a.z() >= kNearPlaneM) != (b.z() >= kNearPlaneM))
        {
          const float s = (kNearPlaneM - a.z()) / (b.z() - a.z());
          const Eigen::Vector3f q = a + s * (b - a);
          const float inv_z = 1.0f / q.z();
          extendPixel(fx * q.x() * inv_z + cx, fy * q.y() * inv_z + cy);
        }
      }
    if (umin > umax)
      continue;  // wholly behind the near plane
    const int u0 = firstPixel(umin, W), u1 = lastPixel(umax, W);
    const int w0 = firstPixel(vmin, H), w1 = lastPixel(vmax, H);
    if (u0 > u1 || w0 > w1)
      continue;
    const Eigen::Vector3f n = R * scene.normal[i];
    const float plane_c = n.dot(p[0]);  // n . X = plane_c on the triangle's plane; camera at the origin
    if (cull_back_faces && plane_c >= 0.0f)
      continue;  // facing away from the camera (or seen edge-on)
    if (std::abs(plane_c) < 1e-9f)
      continue;

    // Edge functions e_k(d) = d . (p_k x p_k+1) for the pixel ray d = (x, y, 1): linear in x and y.
    // Inside when all three share the sign of det(p0, p1, p2) = n . p0, the triangle's orientation seen from the origin.
    const float orient = plane_c < 0.0f ? -1.0f : 1.0f;
    Eigen::Vector3f e[3];
    for (int k = 0; k < 3; ++k)
      e[k] = orient * p[k].cross(p[(k + 1) % 3]);
    const float inv_c = 1.0f / plane_c;
    for (int v = w0; v <= w1; ++v)
    {
      const float y = ray_y[static_cast<std::size_t>(v)];
      const std::size_t row = static_cast<std::size_t>(v) * W;
      float* row_inv = &inv_depth[row];
      for (int u = u0; u <= u1; ++u)
      {
        const float x = ray_x[static_cast<std::size_t>(u)];
        const float s0 = e[0].x() * x + e[0].y() * y + e[0].z();
        const float s1 = e[1].x() * x + e[1].y() * y + e[1].z();
        const float s2 = e[2].x() * x + e[2].y() * y + e[2].z();
        if (s0 < 0.0f || s1 < 0.0f || s2 < 0.0f)
          continue;
        const float iz = (n.x() * x + n.y() * y + n.z()) * inv_c;  // 1 / depth
        if (iz <= row_inv[u] || iz > 1.0f / kNearPlaneM)
          continue;
        row_inv[u] = iz;
        triangle[row + static_cast<std::size_t>(u)] = static_cast<std::int32_t>(i);
      }
    }
  }
}
}  // namespace

void renderDepth(const TriangleScene& scene, const CameraIntrinsics& K, const Eigen::Isometry3d& T_base_camera,
                 bool cull_back_faces, DepthImage& out, int threads)
{
  const int W = K.width, H = K.height;
  const std::size_t pixels = static_cast<std::size_t>(W) * H;
  out.width = W;
  out.height = H;
  out.depth_m.assign(pixels, std::numeric_limits<float>::quiet_NaN());
  out.triangle.assign(pixels, -1);
  out.inverse_depth.assign(pixels, 0.0f);

  RasterSetup rs;
  rs.W = W;
  rs.H = H;
  const Eigen::Isometry3f T_camera_base = T_base_camera.inverse().cast<float>();
  rs.R = T_camera_base.linear();
  rs.t = T_camera_base.translation();
  rs.camera_base = T_base_camera.translation().cast<float>();
  rs.fx = static_cast<float>(K.fx);
  rs.fy = static_cast<float>(K.fy);
  rs.cx = static_cast<float>(K.cx);
  rs.cy = static_cast<float>(K.cy);
  rs.ray_x.resize(static_cast<std::size_t>(W));
  rs.ray_y.resize(static_cast<std::size_t>(H));
  for (int u = 0; u < W; ++u)
    rs.ray_x[static_cast<std::size_t>(u)] = (static_cast<float>(u) - rs.cx) / rs.fx;
  for (int v = 0; v < H; ++v)
    rs.ray_y[static_cast<std::size_t>(v)] = (static_cast<float>(v) - rs.cy) / rs.fy;

  // Each vertex moved to the camera frame and projected once, for all the triangles that share it.
  out.vertex_camera.resize(scene.vertices.size());
  out.vertex_pixel.resize(scene.vertices.size());
  for (std::size_t k = 0; k < scene.vertices.size(); ++k)
  {
    const Eigen::Vector3f q = rs.R * scene.vertices[k] + rs.t;
    out.vertex_camera[k] = q;
    if (q.z() >= kNearPlaneM)
    {
      const float inv_z = 1.0f / q.z();
      out.vertex_pixel[k] = Eigen::Vector2f(rs.fx * q.x() * inv_z + rs.cx, rs.fy * q.y() * inv_z + rs.cy);
    }
  }
  rs.vertex_camera = out.vertex_camera.data();
  rs.vertex_pixel = out.vertex_pixel.data();

  const std::size_t n = scene.size();
  if (threads < 2 || n < 2 * kTrianglesPerThread)
    rasterize(scene, 0, n, rs, cull_back_faces, out.inverse_depth.data(), out.triangle.data());
  else
  {
    // The second half of the triangles into a z-buffer of its own on another thread, then merged: its pixel wins
    // only where strictly nearer, so the image is the serial one to the bit.
    out.inverse_depth_second.assign(pixels, 0.0f);
    out.triangle_second.assign(pixels, -1);
    parallelFor(2, 2, [&](std::size_t half) {
      if (half == 0)
        rasterize(scene, 0, n / 2, rs, cull_back_faces, out.inverse_depth.data(), out.triangle.data());
      else
        rasterize(scene, n / 2, n, rs, cull_back_faces, out.inverse_depth_second.data(), out.triangle_second.data());
    });
    for (std::size_t k = 0; k < pixels; ++k)
      if (out.triangle_second[k] >= 0 && out.inverse_depth_second[k] > out.inverse_depth[k])
      {
        out.inverse_depth[k] = out.inverse_depth_second[k];
        out.triangle[k] = out.triangle_second[k];
      }
  }
  for (std::size_t k = 0; k < pixels; ++k)
    if (out.triangle[k] >= 0)
      out.depth_m[k] = 1.0f / out.inverse_depth[k];
}

VirtualSensor::VirtualSensor(const RobotModel& model, const CameraIntrinsics& intrinsics,
                             const VirtualSensorSettings& settings, int threads)
  : model_(model)
  , intrinsics_(intrinsics)
  , render_intrinsics_(settings.min_pixel_rad > 0.0 ? intrinsics.scaled(settings.resolution_fraction)
                                                          .withPixelsOf(settings.min_pixel_rad)
                                                    : intrinsics.scaled(settings.resolution_fraction))
  , settings_(settings)
  , threads_(threads)
{
  const auto& geometry = model.geometry();
  double total = 0.0;
  for (std::size_t g = 0; g < geometry.size(); ++g)
  {
    const auto& mesh = geometry[g].mesh;
    for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    {
      const auto& tri = mesh.triangles[t];
      const double area = 0.5 * (mesh.vertices[tri[1]] - mesh.vertices[tri[0]])
                                    .cross(mesh.vertices[tri[2]] - mesh.vertices[tri[0]])
                                    .cast<double>()
                                    .norm();
      if (area <= 0.0)
        continue;
      total += area;
      cumulative_area_.push_back(total);
      triangle_ref_.emplace_back(static_cast<int>(g), static_cast<int>(t));
      triangle_normal_.push_back(
          (mesh.vertices[tri[1]] - mesh.vertices[tri[0]]).cross(mesh.vertices[tri[2]] - mesh.vertices[tri[0]]).normalized());
    }
  }
}

void VirtualSensor::scan(const PosedRobot& posed, const Eigen::Isometry3d& T_base_camera, VirtualScan& out)
{
  if (settings_.mode == VirtualScanMode::Visible)
    scanVisible(posed, T_base_camera, out);
  else
    scanSurface(posed, out);
}

void VirtualSensor::scanVisible(const PosedRobot& posed, const Eigen::Isometry3d& T_base_camera, VirtualScan& out)
{
  scene_.clear();
  scene_.addRobot(model_, posed, MeshDetail::Scan);
  renderDepth(scene_, render_intrinsics_, T_base_camera, true, depth_, threads_);
  out.points.clear();
  out.link_index.clear();
  const Eigen::Isometry3f T = T_base_camera.cast<float>();
  const Eigen::Vector3f camera_base = T.translation();
  const auto& K = render_intrinsics_;
  for (int v = 0; v < depth_.height; ++v)
    for (int u = 0; u < depth_.width; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * depth_.width + u;
      const int tri = depth_.triangle[k];
      if (tri < 0)
        continue;
      const float z = depth_.depth_m[k];
      const Eigen::Vector3f p_camera(static_cast<float>((u - K.cx) / K.fx) * z, static_cast<float>((v - K.cy) / K.fy) * z, z);
      const Eigen::Vector3f p = T * p_camera;
      Eigen::Vector3f n = scene_.normal[tri];
      if (n.dot(camera_base - p) < 0.0f)
        n = -n;
      pcl::PointNormal pt;
      pt.x = p.x();
      pt.y = p.y();
      pt.z = p.z();
      pt.normal_x = n.x();
      pt.normal_y = n.y();
      pt.normal_z = n.z();
      pt.curvature = 0.0f;
      out.points.push_back(pt);
      out.link_index.push_back(scene_.tag[tri]);
    }
  out.points.width = static_cast<std::uint32_t>(out.points.size());
  out.points.height = 1;
  out.points.is_dense = true;
}

namespace
{
// splitmix64: a small, fast generator; deterministic for a seed on every platform (std distributions are not).
struct SplitMix64
{
  std::uint64_t state;
  std::uint64_t next()
  {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  /// Uniform in [0, 1) with 24 bits.
  float unit() { return static_cast<float>(next() >> 40) * (1.0f / 16777216.0f); }
};
}  // namespace

void VirtualSensor::scanSurface(const PosedRobot& posed, VirtualScan& out) const
{
  out.points.clear();
  out.link_index.clear();
  if (cumulative_area_.empty())
    return;
  const double total = cumulative_area_.back();
  const std::size_t count = settings_.surface_density_per_m2 > 0.0
                                ? static_cast<std::size_t>(std::lround(settings_.surface_density_per_m2 * total))
                                : static_cast<std::size_t>(std::max(0, settings_.surface_points));
  SplitMix64 rng{settings_.surface_seed};
  out.points.resize(count);
  out.link_index.resize(count);
  const auto& geometry = model_.geometry();
  for (std::size_t i = 0; i < count; ++i)
  {
    const double draw = (static_cast<double>(rng.next() >> 11) * (1.0 / 9007199254740992.0)) * total;
    const auto it = std::upper_bound(cumulative_area_.begin(), cumulative_area_.end(), draw);
    const std::size_t ti = std::min(static_cast<std::size_t>(it - cumulative_area_.begin()), triangle_ref_.size() - 1);
    const int g = triangle_ref_[ti].first;
    const auto& mesh = geometry[g].mesh;
    const auto& tri = mesh.triangles[triangle_ref_[ti].second];
    const Eigen::Vector3f& a = mesh.vertices[tri[0]];
    const Eigen::Vector3f& b = mesh.vertices[tri[1]];
    const Eigen::Vector3f& c = mesh.vertices[tri[2]];
    const float r1 = std::sqrt(rng.unit()), r2 = rng.unit();
    const Eigen::Vector3f p_link = (1.0f - r1) * a + r1 * (1.0f - r2) * b + r1 * r2 * c;
    const Eigen::Isometry3f& T = posed.T_base_geometry[g];
    pcl::PointNormal& pt = out.points[i];
    pt.getVector3fMap() = T * p_link;
    pt.getNormalVector3fMap() = T.linear() * triangle_normal_[ti];
    pt.curvature = 0.0f;
    out.link_index[i] = geometry[g].link_index;
  }
  out.points.width = static_cast<std::uint32_t>(out.points.size());
  out.points.height = 1;
  out.points.is_dense = true;
}

}  // namespace virtual_sensor_calibration
