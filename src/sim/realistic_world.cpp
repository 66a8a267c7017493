#include "virtual_sensor_calibration/sim/realistic_world.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <set>

namespace virtual_sensor_calibration
{
namespace sim
{
namespace
{
// splitmix64 streams: the same numbers on every platform (the std distributions are not), and one
// independent stream per pixel from a hash of (seed, pixel).
std::uint64_t mix64(std::uint64_t z)
{
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::uint64_t hashPair(std::uint64_t a, std::uint64_t b) { return mix64(a * 0x9E3779B97F4A7C15ULL + mix64(b + 0x632BE59BD9B4E019ULL)); }

struct Rng
{
  std::uint64_t state;
  explicit Rng(std::uint64_t seed) : state(seed) {}
  std::uint64_t next() { return mix64(state += 0x9E3779B97F4A7C15ULL); }
  /// Uniform in [0, 1).
  double unit() { return static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double a, double b) { return a + (b - a) * unit(); }
  double sign() { return (next() >> 63) ? 1.0 : -1.0; }
  double gaussian()
  {
    const double u1 = (static_cast<double>(next() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
    const double u2 = unit();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }
};

Eigen::Isometry3f translation(double x, double y, double z)
{
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.translation() = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
  return T;
}

// A rectangle in the x-y plane of its frame, centred, facing +z.
TriangleMesh makeQuad(double size_x_m, double size_y_m)
{
  TriangleMesh m;
  const float hx = static_cast<float>(0.5 * size_x_m), hy = static_cast<float>(0.5 * size_y_m);
  m.vertices = {{-hx, -hy, 0.f}, {hx, -hy, 0.f}, {hx, hy, 0.f}, {-hx, hy, 0.f}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}};
  return m;
}

// A smooth field bounded by `amplitude`: tanh of a normalised sum of plane waves.
struct SurfaceField
{
  std::vector<Eigen::Vector3d> wave;  ///< wave vectors, rad / m
  std::vector<double> phase;
  double amplitude = 0.0;

  SurfaceField(double amplitude_m, double wavelength_min_m, double wavelength_max_m, std::uint64_t seed, int waves = 8)
    : amplitude(amplitude_m)
  {
    Rng rng(seed);
    const double lo = std::log(std::max(1e-4, wavelength_min_m));
    const double hi = std::log(std::max(wavelength_min_m, wavelength_max_m));
    for (int i = 0; i < waves; ++i)
    {
      Eigen::Vector3d dir(rng.gaussian(), rng.gaussian(), rng.gaussian());
      dir.normalize();
      const double lambda = std::exp(rng.uniform(lo, hi));
      wave.push_back(dir * (2.0 * M_PI / lambda));
      phase.push_back(rng.uniform(0.0, 2.0 * M_PI));
    }
  }
  double operator()(const Eigen::Vector3f& p) const
  {
    double s = 0.0;
    for (std::size_t i = 0; i < wave.size(); ++i)
      s += std::sin(wave[i].dot(p.cast<double>()) + phase[i]);
    s *= std::sqrt(2.0 / std::max<std::size_t>(1, wave.size()));  // unit variance
    return amplitude * std::tanh(s);
  }
};

// Splits every edge longer than `max_edge_m` at its midpoint, in passes, until none is: a triangle with one,
// two or three long edges becomes two, three or four. Midpoints are shared, so the mesh stays conforming.
TriangleMesh splitLongEdges(const TriangleMesh& mesh, double max_edge_m)
{
  TriangleMesh cur = mesh;
  const float max2 = static_cast<float>(max_edge_m * max_edge_m);
  for (int pass = 0; pass < 32; ++pass)
  {
    std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> mid;
    auto isLong = [&](std::uint32_t a, std::uint32_t b) { return (cur.vertices[a] - cur.vertices[b]).squaredNorm() > max2; };
    auto midpoint = [&](std::uint32_t a, std::uint32_t b) {
      const auto key = std::make_pair(std::min(a, b), std::max(a, b));
      auto it = mid.find(key);
      if (it == mid.end())
      {
        it = mid.emplace(key, static_cast<std::uint32_t>(cur.vertices.size())).first;
        const Eigen::Vector3f p = 0.5f * (cur.vertices[key.first] + cur.vertices[key.second]);
        cur.vertices.push_back(p);
      }
      return it->second;
    };
    std::vector<std::array<std::uint32_t, 3>> out;
    out.reserve(cur.triangles.size() * 2);
    bool split = false;
    for (auto t : cur.triangles)
    {
      bool l[3];
      int count = 0;
      for (int e = 0; e < 3; ++e)
        count += (l[e] = isLong(t[e], t[(e + 1) % 3])) ? 1 : 0;
      if (count == 0)
      {
        out.push_back(t);
        continue;
      }
      split = true;
      // Rotate the corners (the winding stays) so that edge 0 (t0 t1) is long and, with two, edge 1 too.
      for (int r = 0; r < 3 && !(l[0] && (count != 2 || l[1])); ++r)
      {
        t = {t[1], t[2], t[0]};
        const bool l0 = l[0];
        l[0] = l[1];
        l[1] = l[2];
        l[2] = l0;
      }
      const std::uint32_t a = t[0], b = t[1], c = t[2];
      const std::uint32_t m_ab = midpoint(a, b);
      if (count == 1)
      {
        out.push_back({a, m_ab, c});
        out.push_back({m_ab, b, c});
      }
      else if (count == 2)
      {
        const std::uint32_t m_bc = midpoint(b, c);
        out.push_back({m_ab, b, m_bc});
        out.push_back({a, m_ab, m_bc});
        out.push_back({a, m_bc, c});
      }
      else
      {
        const std::uint32_t m_bc = midpoint(b, c), m_ca = midpoint(c, a);
        out.push_back({a, m_ab, m_ca});
        out.push_back({m_ab, b, m_bc});
        out.push_back({m_ca, m_bc, c});
        out.push_back({m_ab, m_bc, m_ca});
      }
    }
    cur.triangles.swap(out);
    if (!split)
      break;
  }
  return cur;
}

// k x k split of every triangle; points on a shared edge are made once, so neighbours share them.
TriangleMesh subdivide(const TriangleMesh& mesh, int k)
{
  if (k <= 1)
    return mesh;
  TriangleMesh out;
  out.vertices = mesh.vertices;
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> edge_first;  // first of k - 1 interior points
  auto edgePoint = [&](std::uint32_t a, std::uint32_t b, int step) -> std::uint32_t {
    if (step == 0)
      return a;
    if (step == k)
      return b;
    const std::uint32_t lo = std::min(a, b), hi = std::max(a, b);
    auto it = edge_first.find({lo, hi});
    if (it == edge_first.end())
    {
      const std::uint32_t first = static_cast<std::uint32_t>(out.vertices.size());
      const Eigen::Vector3f p = mesh.vertices[lo], q = mesh.vertices[hi];
      for (int s = 1; s < k; ++s)
        out.vertices.push_back(p + (q - p) * (static_cast<float>(s) / k));
      it = edge_first.emplace(std::make_pair(lo, hi), first).first;
    }
    const int from_lo = a == lo ? step : k - step;
    return it->second + static_cast<std::uint32_t>(from_lo - 1);
  };
  std::vector<std::uint32_t> grid;
  for (const auto& t : mesh.triangles)
  {
    const Eigen::Vector3f a = mesh.vertices[t[0]], b = mesh.vertices[t[1]], c = mesh.vertices[t[2]];
    // grid point (i, j) = a + i/k (b - a) + j/k (c - a), i + j <= k
    grid.assign(static_cast<std::size_t>((k + 1) * (k + 1)), 0);
    auto at = [&](int i, int j) -> std::uint32_t& { return grid[static_cast<std::size_t>(i * (k + 1) + j)]; };
    for (int i = 0; i <= k; ++i)
      for (int j = 0; i + j <= k; ++j)
      {
        if (j == 0)
          at(i, j) = edgePoint(t[0], t[1], i);
        else if (i == 0)
          at(i, j) = edgePoint(t[0], t[2], j);
        else if (i + j == k)
          at(i, j) = edgePoint(t[1], t[2], j);
        else
        {
          at(i, j) = static_cast<std::uint32_t>(out.vertices.size());
          out.vertices.push_back(a + (b - a) * (static_cast<float>(i) / k) + (c - a) * (static_cast<float>(j) / k));
        }
      }
    for (int i = 0; i < k; ++i)
      for (int j = 0; i + j < k; ++j)
      {
        out.triangles.push_back({at(i, j), at(i + 1, j), at(i, j + 1)});
        if (i + j < k - 1)
          out.triangles.push_back({at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)});
      }
  }
  return out;
}

// A tube of `radius` along a polyline, with caps.
TriangleMesh makeTube(const std::vector<Eigen::Vector3d>& path, double radius, int sides = 12)
{
  TriangleMesh m;
  const std::size_t n = path.size();
  if (n < 2)
    return m;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < n; ++j)
  {
    const Eigen::Vector3d tangent = (path[std::min(j + 1, n - 1)] - path[j > 0 ? j - 1 : 0]).normalized();
    if (j == 0)
    {
      normal = tangent.unitOrthogonal();
    }
    else
    {
      normal = normal - normal.dot(tangent) * tangent;  // parallel transport: no twist
      if (normal.norm() < 1e-6)
        normal = tangent.unitOrthogonal();
      normal.normalize();
    }
    const Eigen::Vector3d binormal = tangent.cross(normal);
    for (int s = 0; s < sides; ++s)
    {
      const double a = 2.0 * M_PI * s / sides;
      m.vertices.push_back((path[j] + radius * (std::cos(a) * normal + std::sin(a) * binormal)).cast<float>());
    }
  }
  for (std::size_t j = 0; j + 1 < n; ++j)
    for (int s = 0; s < sides; ++s)
    {
      const std::uint32_t a = static_cast<std::uint32_t>(j * sides + s);
      const std::uint32_t b = static_cast<std::uint32_t>(j * sides + (s + 1) % sides);
      const std::uint32_t c = a + sides, d = b + sides;
      m.triangles.push_back({a, b, c});
      m.triangles.push_back({b, d, c});
    }
  const std::uint32_t start = static_cast<std::uint32_t>(m.vertices.size());
  m.vertices.push_back(path.front().cast<float>());
  m.vertices.push_back(path.back().cast<float>());
  const std::uint32_t last_ring = static_cast<std::uint32_t>((n - 1) * sides);
  for (int s = 0; s < sides; ++s)
  {
    const std::uint32_t s0 = static_cast<std::uint32_t>(s), s1 = static_cast<std::uint32_t>((s + 1) % sides);
    m.triangles.push_back({start, s1, s0});
    m.triangles.push_back({start + 1, last_ring + s0, last_ring + s1});
  }
  return m;
}

Eigen::Vector3d catmullRom(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& p2,
                           const Eigen::Vector3d& p3, double t)
{
  const double t2 = t * t, t3 = t2 * t;
  return 0.5 * ((2.0 * p1) + (-p0 + p2) * t + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2 +
                (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t3);
}

JointPositions zeroJoints(const RobotModel& model)
{
  JointPositions j;
  for (const auto& n : model.activeJointNames())
    j[n] = 0.0;
  return j;
}

bool samePose(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b)
{
  return (a.matrix() - b.matrix()).cwiseAbs().maxCoeff() < 1e-9;
}

// Moves every vertex along its (area-weighted) normal by offset_m(position).
void displaceAlongNormals(TriangleMesh& mesh, const std::function<double(const Eigen::Vector3f&)>& offset_m)
{
  std::vector<Eigen::Vector3f> normal(mesh.vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& t : mesh.triangles)
  {
    const Eigen::Vector3f n = (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    for (int c = 0; c < 3; ++c)
      normal[t[c]] += n;
  }
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
  {
    const float len = normal[i].norm();
    if (len > 0.0f)
      mesh.vertices[i] += static_cast<float>(offset_m(mesh.vertices[i])) * (normal[i] / len);
  }
}
}  // namespace

RealisticWorld::RealisticWorld(std::shared_ptr<const RobotModel> model, const RealisticWorldSettings& settings,
                               unsigned seed)
  : model_(std::move(model)), settings_(settings), seed_(seed)
{
  const auto& geometry = model_->geometry();
  if (geometry.empty())
    throw InputError("realistic world: the robot model '" + model_->name() + "' has no geometry");

  // The world robot: long edges split to a third of the shortest wavelength first (primitive meshes have
  // long, thin faces), then each link's share of the triangles follows its share of the surface area.
  double total_area = 0.0;
  for (const auto& g : geometry)
    total_area += g.mesh.surfaceArea();
  const double max_edge_m = std::max(0.002, settings_.surface_offset_wavelength_min_m / 3.0);
  for (std::size_t g = 0; g < geometry.size(); ++g)
  {
    const TriangleMesh& mesh = geometry[g].mesh;
    LinkGeometry world = geometry[g];
    world.mesh = weldVertices(mesh);
    if (settings_.min_robot_triangles > 0)
      world.mesh = splitLongEdges(world.mesh, max_edge_m);
    const double share = total_area > 0.0 ? mesh.surfaceArea() / total_area : 1.0 / geometry.size();
    const double wanted = std::max(0, settings_.min_robot_triangles) * share;
    const std::size_t n = world.mesh.triangles.size();
    const int k = n == 0 ? 1 : std::max(1, static_cast<int>(std::ceil(std::sqrt(wanted / n))));
    world.mesh = subdivide(world.mesh, k);
    const SurfaceField field(settings_.surface_offset_max_m, settings_.surface_offset_wavelength_min_m,
                             settings_.surface_offset_wavelength_max_m, hashPair(seed_, 1000 + g));
    displaceAlongNormals(world.mesh, [&](const Eigen::Vector3f& p) { return field(p); });
    robot_bvh_.push_back(std::make_shared<const MeshBvh>(world.mesh));
    robot_geometry_.push_back(std::move(world));
  }

  // Which joints move which link, from the zero pose and one small motion of each joint.
  const JointPositions zero = zeroJoints(*model_);
  const PosedRobot posed0 = model_->forwardKinematics(zero);
  const std::size_t links = model_->linkNames().size();
  std::vector<std::set<std::string>> movers(links);
  for (const auto& name : model_->activeJointNames())
  {
    JointPositions moved = zero;
    moved[name] += 0.3;
    const PosedRobot posed = model_->forwardKinematics(moved);
    for (std::size_t l = 0; l < links; ++l)
      if (!samePose(posed.T_base_link[l], posed0.T_base_link[l]))
        movers[l].insert(name);
  }
  std::vector<bool> has_geometry(links, false);
  for (const auto& g : geometry)
    has_geometry[static_cast<std::size_t>(g.link_index)] = true;

  const int root = model_->linkIndex(model_->rootLink());
  for (std::size_t g = 0; g < geometry.size(); ++g)
    if (geometry[g].link_index == root)
    {
      const Eigen::AlignedBox3f b = geometry[g].mesh.bounds();
      for (int c = 0; c < 8; ++c)
        base_box_.extend((posed0.T_base_geometry[g] * b.corner(static_cast<Eigen::AlignedBox3f::CornerType>(c))).cast<double>());
    }

  // The arm's chain: from the root, one link per number of joints that move it, up to the tool link.
  tool_link_ = model_->linkIndex(settings_.tool_link);
  if (tool_link_ < 0)
  {
    std::size_t best = 0;
    for (std::size_t l = 0; l < links; ++l)
      if (movers[l].size() > movers[best].size() ||
          (movers[l].size() == movers[best].size() && has_geometry[l] && !has_geometry[best]))
        best = l;
    tool_link_ = static_cast<int>(best);
  }
  const auto& tool_movers = movers[static_cast<std::size_t>(tool_link_)];
  std::map<std::size_t, int> chain_by_depth;
  for (std::size_t l = 0; l < links; ++l)
  {
    if (static_cast<int>(l) == tool_link_ ||
        !std::includes(tool_movers.begin(), tool_movers.end(), movers[l].begin(), movers[l].end()))
      continue;
    if (movers[l].empty() && static_cast<int>(l) != root)
      continue;  // a fixed frame beside the base (a table, a camera mount) is not on the arm
    const auto it = chain_by_depth.find(movers[l].size());
    if (it == chain_by_depth.end() || (has_geometry[l] && !has_geometry[static_cast<std::size_t>(it->second)]))
      chain_by_depth[movers[l].size()] = static_cast<int>(l);
  }
  std::vector<int> chain;
  for (const auto& c : chain_by_depth)
    chain.push_back(c.second);
  chain.push_back(tool_link_);

  // The cable: on each segment between consecutive joints of the chain, on the outside of the link that
  // carries the segment (above it, or behind it where the segment is vertical), fixed to that link.
  const double cable_r = 0.5 * settings_.cable_diameter_m;
  for (std::size_t i = 0; i + 1 < chain.size(); ++i)
  {
    const Eigen::Isometry3d& T_a = posed0.T_base_link[static_cast<std::size_t>(chain[i])];
    const Eigen::Vector3d o = T_a.translation();
    const Eigen::Vector3d seg = posed0.T_base_link[static_cast<std::size_t>(chain[i + 1])].translation() - o;
    const double len = seg.norm();
    if (len < 0.02)
      continue;
    const Eigen::Vector3d axis = seg / len;
    Eigen::Vector3d side = Eigen::Vector3d::UnitZ() - axis.z() * axis;
    if (side.norm() < 0.3)
      side = -Eigen::Vector3d::UnitX() + axis.x() * axis;
    side.normalize();
    double reach = 0.03;
    bool any = false;
    for (std::size_t g = 0; g < geometry.size(); ++g)
    {
      if (geometry[g].link_index != chain[i] && geometry[g].link_index != chain[i + 1])
        continue;
      for (const auto& v : geometry[g].mesh.vertices)
      {
        const Eigen::Vector3d p = (posed0.T_base_geometry[g] * v).cast<double>() - o;
        const double s = p.dot(axis) / len;
        if (s < -0.1 || s > 1.1)
          continue;
        reach = any ? std::max(reach, p.dot(side)) : p.dot(side);
        any = true;
      }
    }
    reach = std::max(reach, 0.0) + cable_r + 0.002;
    const std::vector<double> stations = len > 0.1 ? std::vector<double>{0.2, 0.5, 0.8} : std::vector<double>{0.5};
    for (double s : stations)
    {
      if (i == 0 && s == stations.front())
        cable_points_.push_back({chain[i], T_a.inverse() * (o + reach * side + 0.02 * axis)});
      cable_points_.push_back({chain[i], T_a.inverse() * (o + s * seg + reach * side)});
    }
  }

  // The gripper, along +z of the tool link: body, palm, two fingers (15 cm long in all).
  TriangleMesh tool;
  tool.append(makeCylinder(0.035, 0.07, 24), translation(0.0, 0.0, 0.035));
  tool.append(makeBox({0.10, 0.035, 0.02}), translation(0.0, 0.0, 0.08));
  tool.append(makeBox({0.012, 0.025, 0.06}), translation(0.026, 0.0, 0.12));
  tool.append(makeBox({0.012, 0.025, 0.06}), translation(-0.026, 0.0, 0.12));
  tool_bvh_ = std::make_shared<const MeshBvh>(tool);

  // The cell: table (its top at base z = 0), floor, wall, and clutter away from the base.
  const CellSettings& cell = settings_.cell;
  TriangleMesh env;
  const double table_h = cell.table ? cell.table_size_m.z() : 0.5;
  if (cell.table)
    env.append(makeBox(cell.table_size_m), translation(cell.table_centre_xy_m.x(), cell.table_centre_xy_m.y(), -0.5 * table_h));
  if (cell.floor)
    env.append(makeQuad(10.0, 10.0), translation(0.0, 0.0, -table_h));
  if (cell.wall)
  {
    Eigen::Isometry3f T = translation(-cell.wall_distance_m, 0.0, -table_h + 1.5);
    T.linear() = Eigen::AngleAxisf(static_cast<float>(M_PI / 2.0), Eigen::Vector3f::UnitY()).toRotationMatrix();
    env.append(makeQuad(3.0, 10.0), T);  // faces +x, towards the robot
  }
  if (cell.table)
  {
    Rng rng(hashPair(seed_, cell.clutter_seed));
    int placed = 0;
    for (int attempt = 0; placed < cell.clutter_boxes && attempt < 200; ++attempt)
    {
      const Eigen::Vector3d s(rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.15));
      const double x = cell.table_centre_xy_m.x() + rng.uniform(-0.5, 0.5) * (cell.table_size_m.x() - 0.2);
      const double y = cell.table_centre_xy_m.y() + rng.uniform(-0.5, 0.5) * (cell.table_size_m.y() - 0.2);
      const double yaw = rng.uniform(0.0, M_PI);
      if (std::hypot(x, y) < 0.3)
        continue;  // the base and the boxes that touch it are drawn per scene
      Eigen::Isometry3f T = translation(x, y, 0.5 * s.z());
      T.linear() = Eigen::AngleAxisf(static_cast<float>(yaw), Eigen::Vector3f::UnitZ()).toRotationMatrix();
      env.append(makeBox(s), T);
      ++placed;
    }
  }
  environment_bvh_ = std::make_shared<const MeshBvh>(env);
}

std::size_t RealisticWorld::robotTriangleCount() const
{
  std::size_t n = 0;
  for (const auto& g : robot_geometry_)
    n += g.mesh.triangles.size();
  return n;
}

RealisticScene RealisticWorld::drawScene(unsigned seed) const
{
  Rng rng(hashPair(hashPair(seed_, 0x5CE7E), seed));
  RealisticScene scene;
  CameraIntrinsics K = settings_.nominal_intrinsics;
  const double e = settings_.focal_error_max, p = settings_.principal_point_error_max_px;
  K.fx *= 1.0 + rng.uniform(-e, e);
  K.fy *= 1.0 + rng.uniform(-e, e);
  K.cx += rng.uniform(-p, p);
  K.cy += rng.uniform(-p, p);
  scene.intrinsics = K;
  const RealisticSensorSettings& s = settings_.sensor;
  scene.depth_offset_m = rng.sign() * rng.uniform(s.depth_offset_min_m, s.depth_offset_max_m);
  for (const auto& name : model_->activeJointNames())
  {
    const double sign = rng.sign();
    scene.joint_offsets_rad[name] = sign * rng.uniform(settings_.joint_offset_min_rad, settings_.joint_offset_max_rad);
  }
  scene.fixed_pattern_seed = rng.next();

  // The second robot, to one side, on a pedestal whose top is level with the table's.
  const double table_h = settings_.cell.table ? settings_.cell.table_size_m.z() : 0.5;
  const double d = rng.uniform(settings_.second_robot_min_distance_m, settings_.second_robot_max_distance_m);
  const double phi = rng.uniform(-0.5, 0.5), side = rng.sign(), yaw = rng.uniform(-M_PI, M_PI);
  const Eigen::Vector3d at(d * std::sin(phi), side * d * std::cos(phi), 0.0);
  scene.T_base_second_robot = Eigen::Translation3d(at) * Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ());
  for (const auto& name : model_->activeJointNames())
    scene.second_robot_joints[name] = rng.uniform(-0.8, 0.8);
  if (settings_.second_robot)
    scene.extra_environment.append(makeBox({0.4, 0.4, table_h}), translation(at.x(), at.y(), -0.5 * table_h));

  // Boxes on the table against the base's sides, 0 to 2 mm away from it.
  if (!base_box_.isEmpty())
  {
    std::array<int, 4> sides{0, 1, 2, 3};
    for (int i = 3; i > 0; --i)
      std::swap(sides[static_cast<std::size_t>(i)], sides[static_cast<std::size_t>(rng.next() % (i + 1))]);
    const int n = std::min(4, std::max(0, settings_.base_clutter_boxes));
    const double top = settings_.cell.table ? 0.0 : base_box_.min().z();
    for (int i = 0; i < n; ++i)
    {
      const int sd = sides[static_cast<std::size_t>(i)];
      const int axis = sd / 2;  // 0: x, 1: y
      const double dir = (sd % 2) ? 1.0 : -1.0;
      const Eigen::Vector3d size(rng.uniform(0.06, 0.15), rng.uniform(0.06, 0.15), rng.uniform(0.05, 0.2));
      const double gap = rng.uniform(0.0, 0.002);
      Eigen::Vector3d c;
      const double face = dir > 0 ? base_box_.max()[axis] : base_box_.min()[axis];
      c[axis] = face + dir * (0.5 * size[axis] + gap);
      const int other = 1 - axis;
      const double half = 0.5 * (base_box_.max()[other] - base_box_.min()[other]);
      c[other] = 0.5 * (base_box_.max()[other] + base_box_.min()[other]) + rng.uniform(-half, half);
      c.z() = top + 0.5 * size.z();
      scene.extra_environment.append(makeBox(size), translation(c.x(), c.y(), c.z()));
    }
  }
  return scene;
}

TriangleMesh RealisticWorld::cableMesh(const PosedRobot& posed) const
{
  std::vector<Eigen::Vector3d> control;
  for (const auto& c : cable_points_)
    control.push_back(posed.T_base_link[static_cast<std::size_t>(c.link)] * c.p_link);
  if (control.size() < 2)
    return {};
  std::vector<Eigen::Vector3d> path;
  const std::size_t n = control.size();
  for (std::size_t i = 0; i + 1 < n; ++i)
  {
    const Eigen::Vector3d& p0 = control[i > 0 ? i - 1 : 0];
    const Eigen::Vector3d& p3 = control[std::min(i + 2, n - 1)];
    const int steps = std::max(2, static_cast<int>(std::ceil((control[i + 1] - control[i]).norm() / 0.01)));
    for (int s = 0; s < steps; ++s)
      path.push_back(catmullRom(p0, control[i], control[i + 1], p3, static_cast<double>(s) / steps));
  }
  path.push_back(control.back());
  return makeTube(path, 0.5 * settings_.cable_diameter_m);
}

RealisticFrame RealisticWorld::render(const RealisticScene& scene, const JointPositions& nominal_joints,
                                      const Eigen::Isometry3d& T_base_camera, unsigned seed) const
{
  RealisticFrame frame;
  frame.world_joints = nominal_joints;
  for (auto& j : frame.world_joints)
  {
    const auto it = scene.joint_offsets_rad.find(j.first);
    if (it != scene.joint_offsets_rad.end())
      j.second += it->second;
  }
  const PosedRobot posed = model_->forwardKinematics(frame.world_joints);

  RayScene rays;
  for (std::size_t g = 0; g < robot_bvh_.size(); ++g)
    rays.add(robot_bvh_[g], posed.T_base_geometry[g], static_cast<int>(WorldPart::Robot));
  if (settings_.second_robot)
  {
    const PosedRobot posed2 = model_->forwardKinematics(scene.second_robot_joints);
    const Eigen::Isometry3f T = scene.T_base_second_robot.cast<float>();
    for (std::size_t g = 0; g < robot_bvh_.size(); ++g)
      rays.add(robot_bvh_[g], T * posed2.T_base_geometry[g], static_cast<int>(WorldPart::SecondRobot));
  }
  if (settings_.tool && tool_link_ >= 0)
    rays.add(tool_bvh_, posed.T_base_link[static_cast<std::size_t>(tool_link_)].cast<float>(),
             static_cast<int>(WorldPart::Tool));
  if (settings_.cable)
  {
    const TriangleMesh cable = cableMesh(posed);
    if (!cable.empty())
      rays.add(std::make_shared<const MeshBvh>(cable), Eigen::Isometry3f::Identity(), static_cast<int>(WorldPart::Cable));
  }
  rays.add(environment_bvh_, Eigen::Isometry3f::Identity(), static_cast<int>(WorldPart::Environment));
  if (!scene.extra_environment.empty())
    rays.add(std::make_shared<const MeshBvh>(scene.extra_environment), Eigen::Isometry3f::Identity(),
             static_cast<int>(WorldPart::Environment));

  const CameraIntrinsics& K = scene.intrinsics;
  const int W = K.width, H = K.height;
  const std::size_t n = static_cast<std::size_t>(W) * H;
  const RealisticSensorSettings& s = settings_.sensor;
  const bool effects = s.enabled;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const Eigen::Matrix3f R = T_base_camera.linear().cast<float>();
  const Eigen::Vector3f origin = T_base_camera.translation().cast<float>();

  // One ray per pixel, through a jittered point of the pixel: depth, point and normal (camera frame).
  frame.exact_depth_m.assign(n, nan);
  frame.part.assign(n, static_cast<std::uint8_t>(WorldPart::None));
  std::vector<Eigen::Vector3f> point(n, Eigen::Vector3f::Zero()), normal(n, Eigen::Vector3f::Zero());
  std::vector<float> cos_incidence(n, 1.0f);
  const std::uint64_t frame_seed = hashPair(hashPair(seed_, 0xF4A3E), seed);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * W + u;
      double du = 0.0, dv = 0.0;
      if (effects)
      {
        Rng rng(hashPair(frame_seed, k));
        du = s.lateral_sigma_px * rng.gaussian();
        dv = s.lateral_sigma_px * rng.gaussian();
      }
      const Eigen::Vector3f d_camera(static_cast<float>((u + du - K.cx) / K.fx), static_cast<float>((v + dv - K.cy) / K.fy), 1.0f);
      RayScene::Hit hit;
      if (!rays.intersect(origin, R * d_camera, kRayNearPlaneM, std::numeric_limits<float>::max(), false, hit))
        continue;
      frame.exact_depth_m[k] = hit.t;
      frame.part[k] = static_cast<std::uint8_t>(rays.tag(hit.instance));
      point[k] = hit.t * d_camera;
      Eigen::Vector3f nc = R.transpose() * rays.normalBase(hit);
      if (nc.dot(d_camera) > 0.0f)
        nc = -nc;  // towards the camera
      normal[k] = nc;
      cos_incidence[k] = std::min(1.0f, std::abs(nc.dot(d_camera.normalized())));
    }

  // Multipath in concave corners: probes around each pixel, out to multipath_radius_m on the surface.
  const double cos_min_angle = std::cos(s.multipath_min_angle_rad);
  auto multipathBias = [&](int u, int v) -> double {
    const std::size_t k = static_cast<std::size_t>(v) * W + u;
    const Eigen::Vector3f& p = point[k];
    const Eigen::Vector3f& np = normal[k];
    const double r_px = s.multipath_radius_m * K.fx / std::max(0.1f, frame.exact_depth_m[k]);
    double best = 0.0;
    for (int ring = 1; ring <= 3; ++ring)
      for (int a = 0; a < 8; ++a)
      {
        const double angle = (a + 0.5 * (ring % 2)) * (M_PI / 4.0);
        const double r = r_px * ring / 3.0;
        const int uu = u + static_cast<int>(std::lround(r * std::cos(angle)));
        const int vv = v + static_cast<int>(std::lround(r * std::sin(angle)));
        if (uu < 0 || vv < 0 || uu >= W || vv >= H)
          continue;
        const std::size_t kk = static_cast<std::size_t>(vv) * W + uu;
        if (!std::isfinite(frame.exact_depth_m[kk]))
          continue;
        const Eigen::Vector3f w = point[kk] - p;
        const double dist = w.norm();
        if (!(dist > 1e-4) || dist > s.multipath_radius_m)
          continue;
        const double c = np.dot(normal[kk]);
        if (c > cos_min_angle)
          continue;
        // Concave: each surface lies in front of the other.
        if (np.dot(w) < 0.2 * dist || normal[kk].dot(-w) < 0.2 * dist)
          continue;
        best = std::max(best, (1.0 - dist / s.multipath_radius_m) * std::sqrt(std::max(0.0, 1.0 - c * c)));
      }
    return s.multipath_max_m * best;
  };

  frame.cloud.reset(new pcl::PointCloud<pcl::PointXYZ>(static_cast<std::uint32_t>(W), static_cast<std::uint32_t>(H)));
  frame.cloud->is_dense = false;
  frame.flying.assign(n, 0);
  frame.robot_mask.assign(n, 0);
  const double cos_grazing_cap = std::cos(80.0 * kDegToRad);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * W + u;
      pcl::PointXYZ& out = frame.cloud->points[k];
      out.x = out.y = out.z = nan;
      const float z0 = frame.exact_depth_m[k];
      if (!std::isfinite(z0))
        continue;
      double z = z0;
      bool flying = false;
      if (effects)
      {
        // The same draws for every pixel, whatever it sees.
        Rng rng(hashPair(frame_seed ^ 0xA5A5A5A5ULL, k));
        const double r_fly = rng.unit(), r_mix = rng.unit(), r_tail = rng.unit(), r_drop = rng.unit();
        const double g_axial = rng.gaussian();
        if (s.flying_pixels)
        {
          // The largest depth step to a neighbour one, then two pixels away, off this pixel's surface plane
          // (a slanted surface is continuous, not an edge).
          double step[3] = {0.0, 0.0, 0.0}, other[3] = {z0, z0, z0};
          const Eigen::Vector3f& n_p = normal[k];
          const float plane = n_p.dot(point[k]);
          for (int dv = -2; dv <= 2; ++dv)
            for (int du = -2; du <= 2; ++du)
            {
              const int ring = std::max(std::abs(du), std::abs(dv)), uu = u + du, vv = v + dv;
              if (ring == 0 || uu < 0 || vv < 0 || uu >= W || vv >= H)
                continue;
              const std::size_t kk = static_cast<std::size_t>(vv) * W + uu;
              const float zn = frame.exact_depth_m[kk];
              if (!std::isfinite(zn))
                continue;
              const float along = n_p.dot(point[kk]) / zn;  // n . ray of the neighbour, ray with z = 1
              const float z_plane = std::abs(along) > 1e-6f ? plane / along : z0;
              const double off_plane = z_plane > 0.0f ? std::abs(zn - z_plane) : std::abs(zn - z0);
              if (off_plane > s.flying_edge_m && std::abs(zn - z0) > step[ring])
              {
                step[ring] = std::abs(zn - z0);
                other[ring] = zn;
              }
            }
          if (step[1] > s.flying_edge_m && r_fly < s.flying_rate_adjacent)
          {
            z = z0 + r_mix * (other[1] - z0);
            flying = true;
          }
          else if (step[1] <= s.flying_edge_m && step[2] > s.flying_edge_m && r_fly < s.flying_rate_second)
          {
            z = z0 + 0.4 * r_mix * (other[2] - z0);
            flying = true;
          }
        }
        if (s.multipath && !flying)
          z += multipathBias(u, v);
        Rng pattern(hashPair(scene.fixed_pattern_seed, k));
        z = scene.depth_scale * z + scene.depth_offset_m + s.fixed_pattern_sigma_m * pattern.gaussian();
        double sigma = s.axial_sigma_base_m +
                       s.axial_sigma_quadratic_m * z * z / std::max(cos_grazing_cap, static_cast<double>(cos_incidence[k]));
        if (r_tail < s.axial_outlier_fraction)
          sigma *= s.axial_outlier_scale;
        z += sigma * g_axial;
        if (s.depth_quantum_m > 0.0)
          z = std::round(z / s.depth_quantum_m) * s.depth_quantum_m;
        const double incidence = std::acos(static_cast<double>(cos_incidence[k]));
        double p_drop = s.random_dropout;
        if (incidence > s.grazing_start_rad)
          p_drop = std::max(p_drop, (incidence - s.grazing_start_rad) / std::max(1e-6, s.grazing_full_rad - s.grazing_start_rad));
        if (r_drop < p_drop)
          continue;
      }
      if (z < s.min_range_m || z > s.max_range_m)
        continue;
      out.x = static_cast<float>((u - K.cx) / K.fx * z);
      out.y = static_cast<float>((v - K.cy) / K.fy * z);
      out.z = static_cast<float>(z);
      frame.flying[k] = flying ? 1 : 0;
      frame.robot_mask[k] = (!flying && frame.part[k] == static_cast<std::uint8_t>(WorldPart::Robot)) ? 1 : 0;
    }
  return frame;
}

}  // namespace sim
}  // namespace virtual_sensor_calibration
