#include "virtual_sensor_calibration/sim/ray_caster.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

namespace virtual_sensor_calibration
{
namespace sim
{
namespace
{
constexpr std::uint32_t kLeafSize = 4;
constexpr int kBins = 16;
constexpr int kMaxSahDepth = 48;

// Entry parameter of the ray into a box, clipped to [t0, t1]; false when it misses. A zero direction
// component gives an infinite inverse; the NaN of 0 * inf is then ignored by std::max / std::min.
inline bool slab(const Eigen::AlignedBox3f& box, const Eigen::Vector3f& o, const Eigen::Vector3f& inv_d, float t0,
                 float t1, float& t_enter)
{
  for (int k = 0; k < 3; ++k)
  {
    float ta = (box.min()[k] - o[k]) * inv_d[k];
    float tb = (box.max()[k] - o[k]) * inv_d[k];
    if (ta > tb)
      std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1)
      return false;
  }
  t_enter = t0;
  return true;
}

inline float halfArea(const Eigen::AlignedBox3f& b)
{
  if (b.isEmpty())
    return 0.0f;
  const Eigen::Vector3f e = b.sizes();
  return e.x() * e.y() + e.y() * e.z() + e.z() * e.x();
}
}  // namespace

MeshBvh::MeshBvh(const TriangleMesh& mesh)
{
  const std::size_t n = mesh.triangles.size();
  v0_.reserve(n);
  e1_.reserve(n);
  e2_.reserve(n);
  normal_.reserve(n);
  std::vector<Eigen::AlignedBox3f> boxes;
  std::vector<Eigen::Vector3f> centroids;
  boxes.reserve(n);
  centroids.reserve(n);
  for (const auto& t : mesh.triangles)
  {
    const Eigen::Vector3f& a = mesh.vertices[t[0]];
    const Eigen::Vector3f& b = mesh.vertices[t[1]];
    const Eigen::Vector3f& c = mesh.vertices[t[2]];
    const Eigen::Vector3f n_raw = (b - a).cross(c - a);
    const float len = n_raw.norm();
    v0_.push_back(a);
    e1_.push_back(b - a);
    e2_.push_back(c - a);
    normal_.push_back(len > 0.0f ? Eigen::Vector3f(n_raw / len) : Eigen::Vector3f::Zero());
    Eigen::AlignedBox3f box(a);
    box.extend(b);
    box.extend(c);
    boxes.push_back(box);
    centroids.push_back((a + b + c) / 3.0f);
    bounds_.extend(box);
  }
  order_.resize(n);
  for (std::size_t i = 0; i < n; ++i)
    order_[i] = static_cast<std::uint32_t>(i);
  nodes_.reserve(n > 0 ? 2 * n / kLeafSize + 1 : 1);
  if (n > 0)
    build(0, static_cast<std::uint32_t>(n), boxes, centroids, 0);
}

std::uint32_t MeshBvh::build(std::uint32_t begin, std::uint32_t end, std::vector<Eigen::AlignedBox3f>& boxes,
                             std::vector<Eigen::Vector3f>& centroids, int depth)
{
  const std::uint32_t index = static_cast<std::uint32_t>(nodes_.size());
  nodes_.emplace_back();
  Eigen::AlignedBox3f box, centre_box;
  for (std::uint32_t i = begin; i < end; ++i)
  {
    box.extend(boxes[order_[i]]);
    centre_box.extend(centroids[order_[i]]);
  }
  nodes_[index].box = box;
  const std::uint32_t count = end - begin;
  auto makeLeaf = [&]() {
    nodes_[index].first = begin;
    nodes_[index].count = count;
    return index;
  };
  if (count <= kLeafSize)
    return makeLeaf();

  int axis = 0;
  centre_box.sizes().maxCoeff(&axis);
  const float lo = centre_box.min()[axis], extent = centre_box.max()[axis] - lo;
  std::uint32_t mid = begin;
  // Deep in the tree, median splits bound the depth (and the traversal stack) by log2 of the size.
  if (extent > 1e-9f && depth < kMaxSahDepth)
  {
    // Binned surface-area heuristic along the widest axis of the centroids.
    std::array<Eigen::AlignedBox3f, kBins> bin_box;
    std::array<std::uint32_t, kBins> bin_count{};
    auto binOf = [&](std::uint32_t tri) {
      const int b = static_cast<int>(kBins * (centroids[tri][axis] - lo) / extent);
      return std::min(kBins - 1, std::max(0, b));
    };
    for (std::uint32_t i = begin; i < end; ++i)
    {
      const int b = binOf(order_[i]);
      bin_box[b].extend(boxes[order_[i]]);
      ++bin_count[b];
    }
    std::array<float, kBins - 1> left_cost{};
    Eigen::AlignedBox3f acc;
    std::uint32_t acc_count = 0;
    for (int b = 0; b < kBins - 1; ++b)
    {
      acc.extend(bin_box[b]);
      acc_count += bin_count[b];
      left_cost[b] = halfArea(acc) * acc_count;
    }
    acc.setEmpty();
    acc_count = 0;
    float best_cost = std::numeric_limits<float>::max();
    int best_split = -1;
    for (int b = kBins - 1; b > 0; --b)
    {
      acc.extend(bin_box[b]);
      acc_count += bin_count[b];
      const float cost = left_cost[b - 1] + halfArea(acc) * acc_count;
      if (acc_count < count && cost < best_cost)
      {
        best_cost = cost;
        best_split = b;
      }
    }
    if (best_split > 0)
    {
      const auto it = std::partition(order_.begin() + begin, order_.begin() + end,
                                     [&](std::uint32_t tri) { return binOf(tri) < best_split; });
      mid = static_cast<std::uint32_t>(it - order_.begin());
    }
  }
  if (mid == begin || mid == end)
  {
    // All centroids in one bin (or coincident): split at the median along the axis.
    mid = begin + count / 2;
    std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                     [&](std::uint32_t a, std::uint32_t b) { return centroids[a][axis] < centroids[b][axis]; });
  }
  build(begin, mid, boxes, centroids, depth + 1);
  const std::uint32_t second = build(mid, end, boxes, centroids, depth + 1);
  nodes_[index].first = second;
  nodes_[index].count = 0;
  return index;
}

bool MeshBvh::intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_min, bool cull_back_faces,
                        Hit& hit) const
{
  if (nodes_.empty())
    return false;
  const Eigen::Vector3f inv_d(1.0f / d.x(), 1.0f / d.y(), 1.0f / d.z());
  std::uint32_t stack[96];
  int top = 0;
  stack[top++] = 0;
  bool found = false;
  float t_enter = 0.0f;
  while (top > 0)
  {
    const Node& node = nodes_[stack[--top]];
    if (!slab(node.box, o, inv_d, t_min, hit.t, t_enter))
      continue;
    if (node.count > 0)
    {
      for (std::uint32_t i = node.first; i < node.first + node.count; ++i)
      {
        const std::uint32_t tri = order_[i];
        const Eigen::Vector3f& e1 = e1_[tri];
        const Eigen::Vector3f& e2 = e2_[tri];
        const Eigen::Vector3f p = d.cross(e2);
        const float det = e1.dot(p);
        // det = -d . (e1 x e2): positive when the ray meets the front face.
        if (cull_back_faces ? !(det > 0.0f) : !(std::abs(det) > 0.0f))
          continue;
        const float inv_det = 1.0f / det;
        const Eigen::Vector3f s = o - v0_[tri];
        const float u = s.dot(p) * inv_det;
        if (u < 0.0f || u > 1.0f)
          continue;
        const Eigen::Vector3f q = s.cross(e1);
        const float v = d.dot(q) * inv_det;
        if (v < 0.0f || u + v > 1.0f)
          continue;
        const float t = e2.dot(q) * inv_det;
        if (t > t_min && t < hit.t)
        {
          hit.t = t;
          hit.triangle = static_cast<int>(tri);
          found = true;
        }
      }
      continue;
    }
    // Visit the nearer child first: push it last.
    const std::uint32_t a = static_cast<std::uint32_t>(&node - nodes_.data()) + 1, b = node.first;
    float ta = 0.0f, tb = 0.0f;
    const bool hit_a = slab(nodes_[a].box, o, inv_d, t_min, hit.t, ta);
    const bool hit_b = slab(nodes_[b].box, o, inv_d, t_min, hit.t, tb);
    if (hit_a && hit_b)
    {
      if (ta <= tb)
      {
        stack[top++] = b;
        stack[top++] = a;
      }
      else
      {
        stack[top++] = a;
        stack[top++] = b;
      }
    }
    else if (hit_a)
      stack[top++] = a;
    else if (hit_b)
      stack[top++] = b;
  }
  return found;
}

int RayScene::add(std::shared_ptr<const MeshBvh> bvh, const Eigen::Isometry3f& T_base_mesh, int tag)
{
  Instance inst;
  inst.R_base_mesh = T_base_mesh.linear();
  inst.t_base_mesh = T_base_mesh.translation();
  const Eigen::AlignedBox3f& b = bvh->bounds();
  if (!b.isEmpty())
    for (int corner = 0; corner < 8; ++corner)
      inst.box_base.extend(T_base_mesh * b.corner(static_cast<Eigen::AlignedBox3f::CornerType>(corner)));
  inst.bvh = std::move(bvh);
  inst.tag = tag;
  instances_.push_back(std::move(inst));
  return static_cast<int>(instances_.size()) - 1;
}

bool RayScene::intersect(const Eigen::Vector3f& o, const Eigen::Vector3f& d, float t_min, float t_max,
                         bool cull_back_faces, Hit& hit) const
{
  const Eigen::Vector3f inv_d(1.0f / d.x(), 1.0f / d.y(), 1.0f / d.z());
  MeshBvh::Hit h;
  h.t = t_max;
  bool found = false;
  float t_enter = 0.0f;
  for (std::size_t i = 0; i < instances_.size(); ++i)
  {
    const Instance& inst = instances_[i];
    if (inst.box_base.isEmpty() || !slab(inst.box_base, o, inv_d, t_min, h.t, t_enter))
      continue;
    const Eigen::Vector3f o_mesh = inst.R_base_mesh.transpose() * (o - inst.t_base_mesh);
    const Eigen::Vector3f d_mesh = inst.R_base_mesh.transpose() * d;
    if (inst.bvh->intersect(o_mesh, d_mesh, t_min, cull_back_faces, h))
    {
      found = true;
      hit.instance = static_cast<int>(i);
      hit.triangle = h.triangle;
    }
  }
  if (found)
    hit.t = h.t;
  return found;
}

Eigen::Vector3f RayScene::normalBase(const Hit& hit) const
{
  const Instance& inst = instances_[static_cast<std::size_t>(hit.instance)];
  return inst.R_base_mesh * inst.bvh->normal(hit.triangle);
}

std::size_t RayScene::triangleCount() const
{
  std::size_t n = 0;
  for (const auto& inst : instances_)
    n += inst.bvh->triangleCount();
  return n;
}

void rayCastDepth(const RayScene& scene, const CameraIntrinsics& K, const Eigen::Isometry3d& T_base_camera,
                  bool cull_back_faces, RayCastImage& out)
{
  const int W = K.width, H = K.height;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  out.width = W;
  out.height = H;
  out.depth_m.assign(n, std::numeric_limits<float>::quiet_NaN());
  out.instance.assign(n, -1);
  out.triangle.assign(n, -1);
  const Eigen::Matrix3f R = T_base_camera.linear().cast<float>();
  const Eigen::Vector3f origin = T_base_camera.translation().cast<float>();
  const float fx = static_cast<float>(K.fx), fy = static_cast<float>(K.fy);
  const float cx = static_cast<float>(K.cx), cy = static_cast<float>(K.cy);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      // Direction (x, y, 1) in the optical frame, so the ray parameter is the depth.
      const Eigen::Vector3f d = R * Eigen::Vector3f((static_cast<float>(u) - cx) / fx, (static_cast<float>(v) - cy) / fy, 1.0f);
      RayScene::Hit hit;
      if (!scene.intersect(origin, d, kRayNearPlaneM, std::numeric_limits<float>::max(), cull_back_faces, hit))
        continue;
      const std::size_t k = static_cast<std::size_t>(v) * W + u;
      out.depth_m[k] = hit.t;
      out.instance[k] = hit.instance;
      out.triangle[k] = hit.triangle;
    }
}

}  // namespace sim
}  // namespace virtual_sensor_calibration
