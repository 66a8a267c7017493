// A ray caster over triangle meshes: one bounding volume hierarchy (BVH) per rigid mesh, built once in the
// mesh's own frame, and a scene of posed instances of them. It is the realistic world's renderer, a code
// path apart from the z-buffer raster of the virtual sensor (renderDepth), so that a bug in one shows
// against the other.
//
// Frames: a MeshBvh lives in its mesh frame; a RayScene places instances by T_base_mesh; rays are given
// in the base frame. Camera images are in the optical frame (z forward, x right, y down), metres.
#pragma once

#include "virtual_sensor_calibration/core/mesh.h"
#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <Eigen/Geometry>

#include <cstdint>
#include <memory>
#include <vector>

namespace virtual_sensor_calibration
{
namespace sim
{
/// A BVH over one triangle mesh (binned surface-area heuristic, up to 4 triangles a leaf). Read-only after
/// construction, so one BVH can be shared by many instances and threads.
class MeshBvh
{
public:
  explicit MeshBvh(const TriangleMesh& mesh);

  struct Hit
  {
    float t = 0.0f;  ///< ray parameter: the hit is origin + t * direction
    int triangle = -1;  ///< index into the mesh's triangles
  };

  /// The nearest hit with t in (t_min, hit.t), Moller-Trumbore per triangle. `hit.t` comes in as the
  /// largest t of interest and is lowered on a hit. Back faces (outward normal along the ray) are skipped
  /// when `cull_back_faces`. Returns whether a nearer hit was found.
  bool intersect(const Eigen::Vector3f& origin, const Eigen::Vector3f& direction, float t_min, bool cull_back_faces,
                 Hit& hit) const;

  const Eigen::AlignedBox3f& bounds() const { return bounds_; }
  std::size_t triangleCount() const { return normal_.size(); }
  /// Unit outward face normal of a mesh triangle, mesh frame.
  const Eigen::Vector3f& normal(int triangle) const { return normal_[static_cast<std::size_t>(triangle)]; }

private:
  struct Node
  {
    Eigen::AlignedBox3f box;
    std::uint32_t first = 0;  ///< leaf: first slot in order_; inner: index of the second child
    std::uint32_t count = 0;  ///< leaf: triangles in it; inner: 0 (the first child is the next node)
  };
  std::uint32_t build(std::uint32_t begin, std::uint32_t end, std::vector<Eigen::AlignedBox3f>& boxes,
                      std::vector<Eigen::Vector3f>& centroids, int depth);

  std::vector<Node> nodes_;
  std::vector<std::uint32_t> order_;  ///< triangle indices in leaf order
  // Per triangle (mesh order): a corner and the two edges from it, and the unit outward normal.
  std::vector<Eigen::Vector3f> v0_, e1_, e2_, normal_;
  Eigen::AlignedBox3f bounds_;
};

/// Posed instances of shared BVHs, each with a tag (who owns the geometry).
class RayScene
{
public:
  struct Hit
  {
    float t = 0.0f;
    int instance = -1;
    int triangle = -1;
  };

  void clear() { instances_.clear(); }
  /// Adds `bvh` placed at T_base_mesh (rigid). Returns the instance index.
  int add(std::shared_ptr<const MeshBvh> bvh, const Eigen::Isometry3f& T_base_mesh, int tag);

  /// Nearest hit of the ray origin + t direction (base frame; t scales with |direction|), t in (t_min, t_max).
  bool intersect(const Eigen::Vector3f& origin_base, const Eigen::Vector3f& direction_base, float t_min, float t_max,
                 bool cull_back_faces, Hit& hit) const;

  int tag(int instance) const { return instances_[static_cast<std::size_t>(instance)].tag; }
  /// Unit outward face normal of a hit, base frame.
  Eigen::Vector3f normalBase(const Hit& hit) const;
  std::size_t instanceCount() const { return instances_.size(); }
  std::size_t triangleCount() const;

private:
  struct Instance
  {
    std::shared_ptr<const MeshBvh> bvh;
    Eigen::Matrix3f R_base_mesh;
    Eigen::Vector3f t_base_mesh;
    Eigen::AlignedBox3f box_base;
    int tag = -1;
  };
  std::vector<Instance> instances_;
};

/// One ray per pixel through the pixel centre (u, v integers, as renderDepth samples): the depth along the
/// optical axis (NaN for no hit in front of the 5 cm near plane), the instance and triangle hit.
struct RayCastImage
{
  int width = 0, height = 0;
  std::vector<float> depth_m;
  std::vector<std::int32_t> instance;  ///< -1 for no hit
  std::vector<std::int32_t> triangle;
};

void rayCastDepth(const RayScene& scene, const CameraIntrinsics& intrinsics, const Eigen::Isometry3d& T_base_camera,
                  bool cull_back_faces, RayCastImage& out);

/// The near plane of rayCastDepth and of the realistic world's renders, metres along the optical axis.
constexpr float kRayNearPlaneM = 0.05f;

}  // namespace sim
}  // namespace virtual_sensor_calibration
