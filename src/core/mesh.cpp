#include "virtual_sensor_calibration/core/mesh.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <iterator>
#include <map>
#include <queue>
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

namespace
{
using Quadric = Eigen::Matrix4d;

// The squared distance of p from the planes a quadric sums.
double quadricError(const Quadric& q, const Eigen::Vector3f& p)
{
  const Eigen::Vector4d h(p.x(), p.y(), p.z(), 1.0);
  return std::max(0.0, h.dot(q * h));
}
}  // namespace

TriangleMesh collapseEdges(const TriangleMesh& input, double max_error_m)
{
  if (!(max_error_m > 0.0) || input.triangles.size() < 4)
    return input;
  TriangleMesh mesh = weldVertices(input);
  const std::size_t V = mesh.vertices.size(), T = mesh.triangles.size();
  auto normalOf = [&](const std::array<std::uint32_t, 3>& t) {
    const Eigen::Vector3f& a = mesh.vertices[t[0]];
    return Eigen::Vector3f((mesh.vertices[t[1]] - a).cross(mesh.vertices[t[2]] - a));
  };
  // Each vertex's quadric: the planes of the triangles around it (each plane's squared distance, unweighted).
  std::vector<Quadric> quadric(V, Quadric::Zero());
  std::vector<std::vector<std::uint32_t>> around(V);  // each vertex's triangles
  for (std::uint32_t t = 0; t < T; ++t)
  {
    const auto& tri = mesh.triangles[t];
    const Eigen::Vector3f n_raw = normalOf(tri);
    const float len = n_raw.norm();
    if (len > 0.0f)
    {
      const Eigen::Vector3d n = (n_raw / len).cast<double>();
      const Eigen::Vector4d plane(n.x(), n.y(), n.z(), -n.dot(mesh.vertices[tri[0]].cast<double>()));
      const Quadric q = plane * plane.transpose();
      for (const std::uint32_t v : tri)
        quadric[v] += q;
    }
    for (const std::uint32_t v : tri)
      around[v].push_back(t);
  }
  // A vertex on an open or shared-by-more-than-two edge stays where it is: the outline of the surface is kept.
  std::vector<bool> fixed(V, false);
  {
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> edge_faces;
    for (const auto& tri : mesh.triangles)
      for (int k = 0; k < 3; ++k)
        ++edge_faces[std::minmax(tri[static_cast<std::size_t>(k)], tri[static_cast<std::size_t>((k + 1) % 3)])];
    for (const auto& e : edge_faces)
      if (e.second != 2)
        fixed[e.first.first] = fixed[e.first.second] = true;
  }
  std::vector<bool> removed_triangle(T, false), removed_vertex(V, false);
  auto neighbours = [&](std::uint32_t v) {
    std::vector<std::uint32_t> out;
    for (const std::uint32_t t : around[v])
      for (const std::uint32_t w : mesh.triangles[t])
        if (w != v)
          out.push_back(w);
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  };
  // The moves of a vertex u onto a neighbour v, cheapest first: u's and v's planes at v. A move's cost only grows
  // (a vertex keeps its place and its quadric only gains planes), so one is checked again when it comes up.
  struct Move
  {
    double cost;
    std::uint32_t u, v;
    bool operator>(const Move& o) const { return cost > o.cost; }
  };
  std::priority_queue<Move, std::vector<Move>, std::greater<Move>> moves;
  const double limit = max_error_m * max_error_m;
  auto offer = [&](std::uint32_t u, std::uint32_t v) {
    if (fixed[u])
      return;
    const double cost = quadricError(quadric[u] + quadric[v], mesh.vertices[v]);
    if (cost <= limit)
      moves.push({cost, u, v});
  };
  for (std::uint32_t u = 0; u < V; ++u)
    for (const std::uint32_t v : neighbours(u))
      offer(u, v);
  while (!moves.empty())
  {
    const Move m = moves.top();
    moves.pop();
    const std::uint32_t u = m.u, v = m.v;
    if (removed_vertex[u] || removed_vertex[v])
      continue;
    const double cost = quadricError(quadric[u] + quadric[v], mesh.vertices[v]);
    if (cost > m.cost)
    {
      if (cost <= limit)
        moves.push({cost, u, v});
      continue;
    }
    // The link condition: u and v share no neighbour but the third corners of their common triangles (else the
    // surface would pinch).
    std::vector<std::uint32_t> opposite;  // none: u and v no longer share an edge
    for (const std::uint32_t t : around[u])
    {
      const auto& tri = mesh.triangles[t];
      if (std::find(tri.begin(), tri.end(), v) == tri.end())
        continue;
      for (const std::uint32_t w : tri)
        if (w != u && w != v)
          opposite.push_back(w);
    }
    if (opposite.empty())
      continue;
    std::sort(opposite.begin(), opposite.end());
    const std::vector<std::uint32_t> nu = neighbours(u), nv = neighbours(v);
    std::vector<std::uint32_t> common;
    std::set_intersection(nu.begin(), nu.end(), nv.begin(), nv.end(), std::back_inserter(common));
    if (common != opposite)
      continue;
    // No triangle that stays may turn over or collapse.
    bool folds = false;
    for (const std::uint32_t t : around[u])
    {
      auto tri = mesh.triangles[t];
      if (std::find(tri.begin(), tri.end(), v) != tri.end())
        continue;
      const Eigen::Vector3f before = normalOf(tri);
      std::replace(tri.begin(), tri.end(), u, v);
      const Eigen::Vector3f after = normalOf(tri);
      if (!(after.dot(before) > 0.2f * after.norm() * before.norm()))
      {
        folds = true;
        break;
      }
    }
    if (folds)
      continue;
    // u onto v: u's triangles with v go, the others take v.
    for (const std::uint32_t t : around[u])
    {
      auto& tri = mesh.triangles[t];
      if (std::find(tri.begin(), tri.end(), v) != tri.end())
      {
        removed_triangle[t] = true;
        for (const std::uint32_t w : tri)
          if (w != u)
            around[w].erase(std::remove(around[w].begin(), around[w].end(), t), around[w].end());
      }
      else
      {
        std::replace(tri.begin(), tri.end(), u, v);
        around[v].push_back(t);
      }
    }
    around[u].clear();
    removed_vertex[u] = true;
    quadric[v] += quadric[u];
    // u's neighbours are v's now: the moves between them and v.
    for (const std::uint32_t w : neighbours(v))
    {
      offer(w, v);
      offer(v, w);
    }
  }
  TriangleMesh out;
  std::vector<std::uint32_t> remap(V, UINT32_MAX);
  for (std::uint32_t t = 0; t < T; ++t)
  {
    if (removed_triangle[t])
      continue;
    std::array<std::uint32_t, 3> c;
    for (std::size_t k = 0; k < 3; ++k)
    {
      std::uint32_t& r = remap[mesh.triangles[t][k]];
      if (r == UINT32_MAX)
      {
        r = static_cast<std::uint32_t>(out.vertices.size());
        out.vertices.push_back(mesh.vertices[mesh.triangles[t][k]]);
      }
      c[k] = r;
    }
    out.triangles.push_back(c);
  }
  return out.triangles.size() < input.triangles.size() ? out : input;
}

TriangleMesh simplifyMesh(const TriangleMesh& input, double max_error_m)
{
  if (!(max_error_m > 0.0) || input.triangles.size() < 64)
    return input;
#ifdef VSC_HAVE_MESHOPTIMIZER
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
  return collapseEdges(input, max_error_m);
#endif
}

}  // namespace virtual_sensor_calibration
