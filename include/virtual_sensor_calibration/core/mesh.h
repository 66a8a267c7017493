// Triangle meshes: loading through assimp, primitive tessellation, and area-weighted sampling data.
#pragma once

#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
/// An indexed triangle mesh. Triangles wind counter-clockwise seen from outside, so the face normal
/// (v1 - v0) x (v2 - v0) points outwards.
struct TriangleMesh
{
  std::vector<Eigen::Vector3f> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;

  bool empty() const { return triangles.empty(); }
  /// Appends `other` moved by T_this_other.
  void append(const TriangleMesh& other, const Eigen::Isometry3f& T_this_other = Eigen::Isometry3f::Identity());
  void scale(const Eigen::Vector3f& factors);
  double surfaceArea() const;
  Eigen::AlignedBox3f bounds() const;
};

TriangleMesh makeBox(const Eigen::Vector3d& size_m);
/// A cylinder along z, centred at the origin, as URDF defines it.
TriangleMesh makeCylinder(double radius_m, double length_m, int segments = 32);
TriangleMesh makeSphere(double radius_m, int rings = 12, int segments = 24);

/// Closest distance from p to the triangle abc (by the region of the triangle's plane the point projects to).
double pointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             const Eigen::Vector3d& c);

/// The mesh with each position one vertex: vertices at the same position (an STL file's, or a COLLADA file's split
/// at its normals) become one, and triangles that then have a repeated corner are left out.
TriangleMesh weldVertices(const TriangleMesh& mesh);

/// The mesh with fewer triangles, within `max_error_m` of the original surface (meshoptimizer's simplifier,
/// its error bound converted from the mesh's extent to metres), its vertices welded first (weldVertices: the
/// simplifier does not join surfaces across a seam of split vertices); the mesh as it is when max_error_m <= 0.
/// Built without meshoptimizer (meshSimplificationAvailable() false), it is collapseEdges(), which keeps more
/// triangles for the same bound.
TriangleMesh simplifyMesh(const TriangleMesh& mesh, double max_error_m);
/// Whether simplifyMesh() is meshoptimizer's.
bool meshSimplificationAvailable();

/// The package's own simplifier, what simplifyMesh() does in a build without meshoptimizer (Ubuntu 20.04 has no
/// package of it): vertices moved onto a neighbour, cheapest first by the squared distances from the planes of the
/// triangles they carried (quadrics, which only add up, so that the bound holds for every plane), as long as that is
/// within `max_error_m`, the surface stays a manifold there and no triangle turns over. Vertices on open edges stay.
/// The remaining vertices are original ones. Welded first; the mesh as it is when max_error_m <= 0 or nothing moves.
TriangleMesh collapseEdges(const TriangleMesh& mesh, double max_error_m);

/// Loads every mesh of a file through assimp (STL binary/ASCII, COLLADA, OBJ, PLY, ...), in metres.
/// Like rviz and MoveIt, the transform of assimp's root node (its up-axis conversion) is skipped, and a
/// COLLADA <unit meter=...> is honoured. Throws InputError naming the file when it cannot be read or
/// holds no triangles.
TriangleMesh loadMeshFile(const std::string& path);

}  // namespace virtual_sensor_calibration
