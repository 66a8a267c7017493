#include "virtual_sensor_calibration/core/mesh.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <vector>

#ifdef VSC_HAVE_MESHOPTIMIZER
#include <meshoptimizer.h>
#endif

namespace virtual_sensor_calibration
{
void TriangleMesh::append(const TriangleMesh& other, const Eigen::Isometry3f& T_this_other)
{
  const auto offset = static_cast<std::uint32_t>(vertices.size());
  vertices.reserve(vertices.size() + other.vertices.size());
  for (const auto& v : other.vertices)
    vertices.push_back(T_this_other * v);
  triangles.reserve(triangles.size() + other.triangles.size());
  for (const auto& t : other.triangles)
    triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
}

void TriangleMesh::scale(const Eigen::Vector3f& factors)
{
  for (auto& v : vertices)
    v = v.cwiseProduct(factors);
  // A mirroring scale flips the winding; keep normals pointing outwards.
  if (factors.x() * factors.y() * factors.z() < 0.0f)
    for (auto& t : triangles)
      std::swap(t[1], t[2]);
}

double TriangleMesh::surfaceArea() const
{
  double area = 0.0;
  for (const auto& t : triangles)
    area += 0.5 * (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]).cast<double>().norm();
  return area;
}

Eigen::AlignedBox3f TriangleMesh::bounds() const
{
  Eigen::AlignedBox3f box;
  for (const auto& v : vertices)
    box.extend(v);
  return box;
}

TriangleMesh makeBox(const Eigen::Vector3d& size_m)
{
  TriangleMesh m;
  const Eigen::Vector3f h = (0.5 * size_m).cast<float>();
  for (int i = 0; i < 8; ++i)
    m.vertices.emplace_back((i & 1) ? h.x() : -h.x(), (i & 2) ? h.y() : -h.y(), (i & 4) ? h.z() : -h.z());
  // Faces as quads (counter-clockwise seen from outside).
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads)
  {
    m.triangles.push_back({std::uint32_t(q[0]), std::uint32_t(q[1]), std::uint32_t(q[2])});
    m.triangles.push_back({std::uint32_t(q[0]), std::uint32_t(q[2]), std::uint32_t(q[3])});
  }
  return m;
}

TriangleMesh makeCylinder(double radius_m, double length_m, int segments)
{
  TriangleMesh m;
  segments = std::max(segments, 3);
  const float r = static_cast<float>(radius_m), hz = static_cast<float>(0.5 * length_m);
  for (int i = 0; i < segments; ++i)
  {
    const double a = 2.0 * M_PI * i / segments;
    const float x = r * static_cast<float>(std::cos(a)), y = r * static_cast<float>(std::sin(a));
    m.vertices.emplace_back(x, y, -hz);
    m.vertices.emplace_back(x, y, hz);
  }
  const auto bottom = static_cast<std::uint32_t>(m.vertices.size());
  m.vertices.emplace_back(0.f, 0.f, -hz);
  m.vertices.emplace_back(0.f, 0.f, hz);
  const std::uint32_t top = bottom + 1;
  for (int i = 0; i < segments; ++i)
  {
    const std::uint32_t a0 = 2 * i, a1 = 2 * i + 1, b0 = 2 * ((i + 1) % segments), b1 = b0 + 1;
    m.triangles.push_back({a0, b0, b1});
    m.triangles.push_back({a0, b1, a1});
    m.triangles.push_back({bottom, b0, a0});
    m.triangles.push_back({top, a1, b1});
  }
  return m;
}

TriangleMesh makeSphere(double radius_m, int rings, int segments)
{
  TriangleMesh m;
  rings = std::max(rings, 2);
  segments = std::max(segments, 3);
  const float r = static_cast<float>(radius_m);
  for (int i = 0; i <= rings; ++i)
  {
    const double phi = M_PI * i / rings;
    for (int j = 0; j < segments; ++j)
    {
      const double theta = 2.0 * M_PI * j / segments;
      m.vertices.emplace_back(r * static_cast<float>(std::sin(phi) * std::cos(theta)),
                              r * static_cast<float>(std::sin(phi) * std::sin(theta)), r * static_cast<float>(std::cos(phi)));
    }
  }
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < segments; ++j)
    {
      const std::uint32_t a = i * segments + j, b = i * segments + (j + 1) % segments;
      const std::uint32_t c = a + segments, d = b + segments;
      if (i > 0)
        m.triangles.push_back({a, c, b});
      if (i < rings - 1)
        m.triangles.push_back({b, c, d});
    }
  return m;
}

double pointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             const Eigen::Vector3d& c)
{
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0)
    return (p - a).norm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3)
    return (p - b).norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0)
    return (p - (a + ab * (d1 / (d1 - d3)))).norm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6)
    return (p - c).norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0)
    return (p - (a + ac * (d2 / (d2 - d6)))).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (p - (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))))).norm();
  const double denom = 1.0 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

bool meshSimplificationAvailable()
{
#ifdef VSC_HAVE_MESHOPTIMIZER
  return true;
#else
  return false;
#endif
}

TriangleMesh weldVertices(const TriangleMesh& mesh)
{
  TriangleMesh out;
  std::map<std::array<float, 3>, std::uint32_t> index;
  std::vector<std::uint32_t> remap(mesh.vertices.size());
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
  {
    const Eigen::Vector3f& v = mesh.vertices[i];
    const std::array<float, 3> key{v.x(), v.y(), v.z()};
    const auto it = index.find(key);
    if (it != index.end())
      remap[i] = it->second;
    else
    {
      remap[i] = static_cast<std::uint32_t>(out.vertices.size());
      index.emplace(key, remap[i]);
      out.vertices.push_back(v);
    }
  }
  for (const auto& t : mesh.triangles)
  {
    const std::array<std::uint32_t, 3> r{remap[t[0]], remap[t[1]], remap[t[2]]};
    if (r[0] != r[1] && r[1] != r[2] && r[0] != r[2])
      out.triangles.push_back(r);
  }
  return out;
}

TriangleMesh simplifyMesh(const TriangleMesh& input, double max_error_m)
{
#ifdef VSC_HAVE_MESHOPTIMIZER
  if (!(max_error_m > 0.0) || input.triangles.size() < 64)
    return input;
  const TriangleMesh mesh = weldVertices(input);
  const float* positions = mesh.vertices.front().data();
  const std::size_t stride = sizeof(Eigen::Vector3f);
  const float scale = meshopt_simplifyScale(positions, mesh.vertices.size(), stride);
  if (!(scale > 0.0f))
    return input;
  std::vector<unsigned int> indices(mesh.triangles.size() * 3);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k)
      indices[3 * t + static_cast<std::size_t>(k)] = mesh.triangles[t][static_cast<std::size_t>(k)];
  std::vector<unsigned int> kept(indices.size());
  // Target no triangle at all: the error bound is what stops the simplifier.
  const std::size_t count =
      meshopt_simplify(kept.data(), indices.data(), indices.size(), positions, mesh.vertices.size(), stride, 0,
                       static_cast<float>(max_error_m) / scale, 0, nullptr);
  if (count == 0 || count >= indices.size())
    return input;
  // Only the vertices still used.
  TriangleMesh out;
  std::vector<std::uint32_t> remap(mesh.vertices.size(), UINT32_MAX);
  out.triangles.resize(count / 3);
  for (std::size_t i = 0; i < count; ++i)
  {
    std::uint32_t& r = remap[kept[i]];
    if (r == UINT32_MAX)
    {
      r = static_cast<std::uint32_t>(out.vertices.size());
      out.vertices.push_back(mesh.vertices[kept[i]]);
    }
    out.triangles[i / 3][i % 3] = r;
  }
  return out;
#else
  (void)max_error_m;
  return input;
#endif
}

}  // namespace virtual_sensor_calibration
