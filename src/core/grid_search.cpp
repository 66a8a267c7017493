#include "grid_search.h"

#include <pcl/point_representation.h>

#include <algorithm>
#include <cmath>
#include <limits>

namespace virtual_sensor_calibration
{
namespace
{
using PointT = LabelledGridSearch::PointT;

struct GridPoint
{
  float x, y, z;
  SearchIndex index;
};

// One label's points in counting-sort order: the points of cell c are points[start[c] .. start[c + 1]),
// cells numbered (iz * ny + iy) * nx + ix, so the cells of an x-row are contiguous. A point within the radius
// of a query lies at most `reach` cells away along each axis (reach * cell >= radius).
struct LabelGrid
{
  float label = 0.0f;
  double ox = 0.0, oy = 0.0, oz = 0.0;  // minimum corner
  double cell = 0.0, inv = 0.0;
  int reach = 1;
  int nx = 1, ny = 1, nz = 1;
  std::vector<std::uint32_t> start;
  std::vector<GridPoint> points;
};

bool finitePoint(const PointT& p)
{
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// The cell coordinate of v along one axis, for finite v; the same expression is used to build and to query.
// std::floor without SSE4.1 is a library call; values beyond +-1e9 (far outside any grid) are clamped.
inline double cellCoordinate(double v, double origin, double inv)
{
  const double x = std::min(std::max((v - origin) * inv, -1e9), 1e9);
  const double t = static_cast<double>(static_cast<std::int64_t>(x));
  return t > x ? t - 1.0 : t;
}

inline float squaredDistance(const GridPoint& p, const PointT& q)
{
  const float dx = q.x - p.x;
  const float dy = q.y - p.y;
  const float dz = q.z - p.z;
  return dx * dx + dy * dy + dz * dz;
}

// Squared gap between q (in cell i) and cell i + d along one axis, made a little smaller so that rounding
// never prunes a cell that holds a candidate.
inline double gapSquared(double q, double origin, double cell, int i, int d)
{
  if (d == 0)
    return 0.0;
  const double face = origin + cell * (d < 0 ? i + d + 1 : i + d);
  const double gap = std::abs(q - face) - cell * 1e-6;
  return gap > 0.0 ? gap * gap : 0.0;
}

// Builds the grid of one label's points with cells of at least `cell` (grown while the box would need more
// than `cap` cells); `radius` sets the reach.
void buildLabelGrid(const std::vector<GridPoint>& pts, double radius, double cell, double cap, LabelGrid& g)
{
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const GridPoint& p : pts)
  {
    lo = lo.cwiseMin(Eigen::Vector3d(p.x, p.y, p.z));
    hi = hi.cwiseMax(Eigen::Vector3d(p.x, p.y, p.z));
  }
  g.ox = lo.x();
  g.oy = lo.y();
  g.oz = lo.z();
  const Eigen::Vector3d extent = hi - lo;
  for (;;)
  {
    const double cells = ((extent / cell).array().floor() + 1.0).prod();
    if (cells <= cap)
      break;
    cell *= std::max(std::cbrt(cells / cap), 1.0 + 1e-3);
  }
  g.cell = cell;
  g.inv = 1.0 / cell;
  g.reach = std::max(1, static_cast<int>(std::ceil(radius / cell)));
  // With the query's expression, so that the box's maximum corner falls in the last cell.
  g.nx = static_cast<int>(cellCoordinate(hi.x(), g.ox, g.inv)) + 1;
  g.ny = static_cast<int>(cellCoordinate(hi.y(), g.oy, g.inv)) + 1;
  g.nz = static_cast<int>(cellCoordinate(hi.z(), g.oz, g.inv)) + 1;
  g.start.assign(static_cast<std::size_t>(g.nx) * g.ny * g.nz + 1, 0);
  std::vector<std::uint32_t> cell_of(pts.size());
  for (std::size_t k = 0; k < pts.size(); ++k)
  {
    const int ix = std::clamp(static_cast<int>(cellCoordinate(pts[k].x, g.ox, g.inv)), 0, g.nx - 1);
    const int iy = std::clamp(static_cast<int>(cellCoordinate(pts[k].y, g.oy, g.inv)), 0, g.ny - 1);
    const int iz = std::clamp(static_cast<int>(cellCoordinate(pts[k].z, g.oz, g.inv)), 0, g.nz - 1);
    const std::size_t c = (static_cast<std::size_t>(iz) * g.ny + iy) * g.nx + ix;
    cell_of[k] = static_cast<std::uint32_t>(c);
    ++g.start[c + 1];
  }
  for (std::size_t c = 1; c < g.start.size(); ++c)
    g.start[c] += g.start[c - 1];
  std::vector<std::uint32_t> cursor(g.start.begin(), g.start.end() - 1);
  g.points.resize(pts.size());
  for (std::size_t k = 0; k < pts.size(); ++k)
    g.points[cursor[cell_of[k]]++] = pts[k];
}

// Mean number of points in the non-empty cells.
double meanOccupancy(const LabelGrid& g)
{
  std::size_t occupied = 0;
  for (std::size_t c = 0; c + 1 < g.start.size(); ++c)
    occupied += g.start[c + 1] != g.start[c];
  return occupied ? static_cast<double>(g.points.size()) / static_cast<double>(occupied) : 0.0;
}

constexpr int kMaxReach = 4;
constexpr double kTargetOccupancy = 4.0;
}  // namespace

struct LabelledGridSearch::Grid
{
  double radius = 0.0;
  std::vector<LabelGrid> labels;  // sorted by label

  const LabelGrid* find(float label) const
  {
    if (labels.size() <= 8)
    {
      for (const LabelGrid& g : labels)
        if (g.label == label)
          return &g;
      return nullptr;
    }
    const auto it = std::lower_bound(labels.begin(), labels.end(), label,
                                     [](const LabelGrid& g, float l) { return g.label < l; });
    return it != labels.end() && it->label == label ? &*it : nullptr;
  }

  // Visits the candidate points of q's label that may lie within sqrt(bound()) of q: the cells up to
  // `reach` away from q's cell along each axis (3 x 3 x 3 for reach 1), nearest layers first, skipping
  // z-layers, y-rows and x-cells whose gap to q exceeds the current bound.
  template <typename Bound, typename Visit>
  static void scan(const LabelGrid& g, const PointT& q, Bound bound, Visit visit)
  {
    const double qx = q.x, qy = q.y, qz = q.z;
    const double fx = cellCoordinate(qx, g.ox, g.inv);
    const double fy = cellCoordinate(qy, g.oy, g.inv);
    const double fz = cellCoordinate(qz, g.oz, g.inv);
    const int m = g.reach;
    // A query more than `reach` cells outside the box has no candidate.
    if (!(fx >= -m && fx < g.nx + m && fy >= -m && fy < g.ny + m && fz >= -m && fz < g.nz + m))
      return;
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
    const double slack = g.cell * 1e-6;
    for (int az = 0; az <= m; ++az)
    {
      bool any_z = false;
      for (int sz = az == 0 ? 1 : -1; sz <= 1; sz += 2)
      {
        const int dz = sz * az, jz = iz + dz;
        const double gz = gapSquared(qz, g.oz, g.cell, iz, dz);
        if (gz > bound())
          continue;
        any_z = true;
        if (jz < 0 || jz >= g.nz)
          continue;
        for (int ay = 0; ay <= m; ++ay)
        {
          bool any_y = false;
          for (int sy = ay == 0 ? 1 : -1; sy <= 1; sy += 2)
          {
            const int dy = sy * ay, jy = iy + dy;
            const double gyz = gz + gapSquared(qy, g.oy, g.cell, iy, dy);
            const double b = bound();
            if (gyz > b)
              continue;
            any_y = true;
            if (jy < 0 || jy >= g.ny)
              continue;
            const double e = std::sqrt(b - gyz) + slack;
            const int lo = std::max({ix - m, 0, static_cast<int>(std::max(cellCoordinate(qx - e, g.ox, g.inv), -1.0))});
            const int hi = std::min({ix + m, g.nx - 1,
                                     static_cast<int>(std::min(cellCoordinate(qx + e, g.ox, g.inv), double(g.nx)))});
            if (lo > hi)
              continue;
            const std::size_t row = (static_cast<std::size_t>(jz) * g.ny + jy) * g.nx;
            const GridPoint* p = g.points.data() + g.start[row + lo];
            const GridPoint* end = g.points.data() + g.start[row + hi + 1];
            for (; p != end; ++p)
              visit(*p);
          }
          if (!any_y)
            break;  // farther rows are farther still
        }
      }
      if (!any_z)
        break;
    }
  }
};

namespace
{
std::shared_ptr<const LabelledGridSearch::Grid> buildGrid(const LabelledGridSearch::PointCloud& cloud,
                                                          const LabelledGridSearch::IndicesConstPtr& indices,
                                                          double radius)
{
  auto grid = std::make_shared<LabelledGridSearch::Grid>();
  grid->radius = radius;

  // The valid points, grouped by label.
  std::vector<std::pair<float, GridPoint>> valid;
  const std::size_t n_in = indices ? indices->size() : cloud.size();
  valid.reserve(n_in);
  for (std::size_t k = 0; k < n_in; ++k)
  {
    const SearchIndex i = indices ? (*indices)[k] : static_cast<SearchIndex>(k);
    if (i < 0 || static_cast<std::size_t>(i) >= cloud.size())
      continue;
    const PointT& p = cloud[i];
    if (finitePoint(p) && std::isfinite(p.intensity))
      valid.push_back({p.intensity, GridPoint{p.x, p.y, p.z, i}});
  }
  if (valid.empty())
    return grid;
  std::stable_sort(valid.begin(), valid.end(),
                   [](const std::pair<float, GridPoint>& a, const std::pair<float, GridPoint>& b) { return a.first < b.first; });

  // Cells of r, grown slightly so that two points within r are at most one cell apart along each axis despite
  // rounding. Where that leaves many points per cell (dense surfaces at a wide radius), cells of r / m with
  // a reach of m cells instead. Each label gets a share of the cell budget proportional to its points.
  const double grown = radius * (1.0 + 1e-6);
  std::vector<GridPoint> pts;
  for (std::size_t b = 0; b < valid.size();)
  {
    std::size_t e = b;
    pts.clear();
    while (e < valid.size() && valid[e].first == valid[b].first)
      pts.push_back(valid[e++].second);
    const double share = static_cast<double>(LabelledGridSearch::kMaxCells) * static_cast<double>(pts.size()) /
                         static_cast<double>(valid.size());
    const double cap = std::max(share, static_cast<double>(LabelledGridSearch::kMinCellsPerLabel));
    grid->labels.emplace_back();
    LabelGrid& g = grid->labels.back();
    g.label = valid[b].first;
    buildLabelGrid(pts, grown, grown, cap, g);
    const int m = std::min(kMaxReach, static_cast<int>(std::lround(std::sqrt(meanOccupancy(g) / kTargetOccupancy))));
    if (m > 1 && g.cell == grown)
      buildLabelGrid(pts, grown, grown / m, cap, g);
    b = e;
  }
  return grid;
}

void setNone(SearchIndices& k_indices, std::vector<float>& k_sqr_distances)
{
  k_indices.assign(1, 0);
  k_sqr_distances.assign(1, std::numeric_limits<float>::max());
}
}  // namespace

LabelledGridSearch::LabelledGridSearch(double radius) : Base(false)
{
  tree_->setPointRepresentation(PointRepresentationConstPtr(new LabelledRepresentation));
  setSearchRadius(radius);
}

LabelledGridSearch::~LabelledGridSearch() = default;

void LabelledGridSearch::setInputCloud(const PointCloudConstPtr& cloud, const IndicesConstPtr& indices)
{
  std::lock_guard<std::mutex> lock(mutex_);
  input_ = cloud;
  indices_ = indices;
  cache_.clear();
  active_.store(nullptr, std::memory_order_release);
  fallback_ready_.store(false, std::memory_order_release);
}

void LabelledGridSearch::setSearchRadius(double r)
{
  std::lock_guard<std::mutex> lock(mutex_);
  radius_ = std::isfinite(r) && r > 0.0 ? r : 0.0;
  active_.store(nullptr, std::memory_order_release);
}

std::size_t LabelledGridSearch::cachedGridCount() const
{
  std::lock_guard<std::mutex> lock(mutex_);
  return cache_.size();
}

const LabelledGridSearch::Grid* LabelledGridSearch::activeGrid() const
{
  const Grid* g = active_.load(std::memory_order_acquire);
  if (g || radius_ <= 0.0 || !input_)
    return g;
  std::lock_guard<std::mutex> lock(mutex_);
  g = active_.load(std::memory_order_relaxed);
  if (g)
    return g;
  for (const auto& entry : cache_)
    if (entry.first == radius_)
      g = entry.second.get();
  if (!g)
  {
    if (cache_.size() >= kMaxCachedRadii)
      cache_.erase(cache_.begin());
    cache_.emplace_back(radius_, buildGrid(*input_, indices_, radius_));
    g = cache_.back().second.get();
  }
  active_.store(g, std::memory_order_release);
  return g;
}

double LabelledGridSearch::cellSize(float label) const
{
  const Grid* grid = activeGrid();
  const LabelGrid* g = grid ? grid->find(label) : nullptr;
  return g ? g->cell : 0.0;
}

bool LabelledGridSearch::ensureFallbackTree() const
{
  if (fallback_ready_.load(std::memory_order_acquire))
    return fallback_usable_;
  std::lock_guard<std::mutex> lock(mutex_);
  if (fallback_ready_.load(std::memory_order_relaxed))
    return fallback_usable_;
  // pcl::KdTreeFLANN keeps no usable index for a cloud without valid points.
  fallback_usable_ = false;
  const std::size_t n = indices_ ? indices_->size() : input_->size();
  for (std::size_t k = 0; k < n && !fallback_usable_; ++k)
  {
    const SearchIndex i = indices_ ? (*indices_)[k] : static_cast<SearchIndex>(k);
    const PointT& p = (*input_)[i];
    fallback_usable_ = finitePoint(p) && std::isfinite(p.intensity);
  }
  if (fallback_usable_)
    tree_->setInputCloud(input_, indices_);
  fallback_ready_.store(true, std::memory_order_release);
  return fallback_usable_;
}

int LabelledGridSearch::nearestKSearch(const PointT& point, int k, SearchIndices& k_indices,
                                       std::vector<float>& k_sqr_distances) const
{
  if (k <= 0)
  {
    k_indices.clear();
    k_sqr_distances.clear();
    return 0;
  }
  if (!input_ || !finitePoint(point) || !std::isfinite(point.intensity))
  {
    setNone(k_indices, k_sqr_distances);
    return 0;
  }
  const Grid* grid = k == 1 ? activeGrid() : nullptr;
  if (!grid)
  {
    const int found = ensureFallbackTree() ? tree_->nearestKSearch(point, k, k_indices, k_sqr_distances) : 0;
    if (found < 1)
      setNone(k_indices, k_sqr_distances);
    return found < 1 ? 0 : found;
  }
  const LabelGrid* g = grid->find(point.intensity);
  if (!g)
  {
    setNone(k_indices, k_sqr_distances);
    return 0;
  }
  const double r2 = grid->radius * grid->radius;
  float best = std::nextafter(static_cast<float>(r2), std::numeric_limits<float>::infinity());
  SearchIndex best_index = -1;
  Grid::scan(*g, point, [&best] { return static_cast<double>(best); },
             [&](const GridPoint& p) {
               const float d = squaredDistance(p, point);
               if (d < best)
               {
                 best = d;
                 best_index = p.index;
               }
             });
  if (best_index < 0 || static_cast<double>(best) > r2)
  {
    setNone(k_indices, k_sqr_distances);
    return 0;
  }
  k_indices.assign(1, best_index);
  k_sqr_distances.assign(1, best);
  return 1;
}

int LabelledGridSearch::radiusSearch(const PointT& point, double radius, SearchIndices& k_indices,
                                     std::vector<float>& k_sqr_distances, unsigned int max_nn) const
{
  k_indices.clear();
  k_sqr_distances.clear();
  if (!input_ || !finitePoint(point) || !std::isfinite(point.intensity) || !(radius >= 0.0))
    return 0;
  const Grid* grid = activeGrid();
  const LabelGrid* g = grid ? grid->find(point.intensity) : nullptr;
  if (!grid || (g && radius > g->cell * g->reach))
  {
    SearchIndices indices;
    std::vector<float> distances;
    if (!ensureFallbackTree() || tree_->radiusSearch(point, radius, indices, distances, 0) < 1)
      return 0;
    for (std::size_t i = 0; i < indices.size(); ++i)
      if ((*input_)[indices[i]].intensity == point.intensity)
      {
        k_indices.push_back(indices[i]);
        k_sqr_distances.push_back(distances[i]);
      }
  }
  else if (g)
  {
    const float r2 = static_cast<float>(radius * radius);
    Grid::scan(*g, point, [r2] { return static_cast<double>(r2) * (1.0 + 1e-6); },
               [&](const GridPoint& p) {
                 const float d = squaredDistance(p, point);
                 if (d <= r2)
                 {
                   k_indices.push_back(p.index);
                   k_sqr_distances.push_back(d);
                 }
               });
  }
  if (sorted_results_ || (max_nn > 0 && k_indices.size() > max_nn))
  {
    std::vector<std::pair<float, SearchIndex>> order(k_indices.size());
    for (std::size_t i = 0; i < order.size(); ++i)
      order[i] = {k_sqr_distances[i], k_indices[i]};
    std::sort(order.begin(), order.end());
    if (max_nn > 0 && order.size() > max_nn)
      order.resize(max_nn);
    k_indices.resize(order.size());
    k_sqr_distances.resize(order.size());
    for (std::size_t i = 0; i < order.size(); ++i)
    {
      k_sqr_distances[i] = order[i].first;
      k_indices[i] = order[i].second;
    }
  }
  return static_cast<int>(k_indices.size());
}

}  // namespace virtual_sensor_calibration
