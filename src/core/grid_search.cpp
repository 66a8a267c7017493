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

// The representation of makeLabelledTree, for the kd-tree fallback.
class LabelledRepresentation : public pcl::PointRepresentation<PointT>
{
public:
  LabelledRepresentation()
  {
    nr_dimensions_ = 4;
    trivial_ = false;
  }
  void copyToFloatArray(const PointT& p, float* out) const override
  {
    out[0] = p.x;
    out[1] = p.y;
    out[2] = p.z;
    out[3] = p.intensity * 1000.0f;
  }
};

struct GridPoint
{
  float x, y, z;
  SearchIndex index;
};

// One label's points in counting-sort order: the points of cell c are points[start[c] .. start[c + 1]),
// cells numbered (iz * ny + iy) * nx + ix, so the cells of an x-row are contiguous.
struct LabelGrid
{
  float label = 0.0f;
  double ox = 0.0, oy = 0.0, oz = 0.0;  // minimum corner
  double cell = 0.0, inv = 0.0;
  int nx = 1, ny = 1, nz = 1;
  std::vector<std::uint32_t> start;
  std::vector<GridPoint> points;
};

bool finitePoint(const PointT& p)
{
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
}

// The cell coordinate of v along one axis; the same expression is used to build and to query.
inline double cellCoordinate(float v, double origin, double inv)
{
  return std::floor((static_cast<double>(v) - origin) * inv);
}

inline float squaredDistance(const GridPoint& p, const PointT& q)
{
  const float dx = q.x - p.x;
  const float dy = q.y - p.y;
  const float dz = q.z - p.z;
  return dx * dx + dy * dy + dz * dz;
}

// Gap between q (in cell i) and the neighbouring cell i + d (d = -1, 0, +1) along one axis, squared, made a
// little smaller so that rounding never prunes a cell that holds a candidate.
inline double gapSquared(float q, double origin, double cell, int i, int d)
{
  if (d == 0)
    return 0.0;
  const double boundary = origin + cell * (d < 0 ? i : i + 1);
  const double gap = std::abs(static_cast<double>(q) - boundary) - cell * 1e-6;
  return gap > 0.0 ? gap * gap : 0.0;
}

constexpr int kOffsets[3] = {0, -1, 1};  // the query's own cell first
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

  // Visits the candidate points of q's label that may lie within sqrt(bound()) of q: the 3 x 3 x 3 cells
  // around q's cell, rows whose gap exceeds the current bound skipped. `visit(point)` sees each candidate.
  template <typename Bound, typename Visit>
  static void scan(const LabelGrid& g, const PointT& q, Bound bound, Visit visit)
  {
    const double fx = cellCoordinate(q.x, g.ox, g.inv);
    const double fy = cellCoordinate(q.y, g.oy, g.inv);
    const double fz = cellCoordinate(q.z, g.oz, g.inv);
    // Also rejects NaN: a query farther than one cell outside the box has no candidate.
    if (!(fx >= -1.0 && fx <= g.nx && fy >= -1.0 && fy <= g.ny && fz >= -1.0 && fz <= g.nz))
      return;
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy), iz = static_cast<int>(fz);
    const double gxm = gapSquared(q.x, g.ox, g.cell, ix, -1);
    const double gxp = gapSquared(q.x, g.ox, g.cell, ix, 1);
    for (int dz : kOffsets)
    {
      const int jz = iz + dz;
      if (jz < 0 || jz >= g.nz)
        continue;
      const double gz = gapSquared(q.z, g.oz, g.cell, iz, dz);
      for (int dy : kOffsets)
      {
        const int jy = iy + dy;
        if (jy < 0 || jy >= g.ny)
          continue;
        const double gyz = gz + gapSquared(q.y, g.oy, g.cell, iy, dy);
        const double b = bound();
        if (gyz > b)
          continue;
        int lo = gxm + gyz > b ? ix : ix - 1;
        int hi = gxp + gyz > b ? ix : ix + 1;
        lo = std::max(lo, 0);
        hi = std::min(hi, g.nx - 1);
        if (lo > hi)
          continue;
        const std::size_t row = (static_cast<std::size_t>(jz) * g.ny + jy) * g.nx;
        const GridPoint* p = g.points.data() + g.start[row + lo];
        const GridPoint* end = g.points.data() + g.start[row + hi + 1];
        for (; p != end; ++p)
          visit(*p);
      }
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

  // The valid points with their labels.
  std::vector<GridPoint> valid;
  std::vector<float> label_of;
  const std::size_t n_in = indices ? indices->size() : cloud.size();
  valid.reserve(n_in);
  label_of.reserve(n_in);
  for (std::size_t k = 0; k < n_in; ++k)
  {
    const SearchIndex i = indices ? (*indices)[k] : static_cast<SearchIndex>(k);
    if (i < 0 || static_cast<std::size_t>(i) >= cloud.size())
      continue;
    const PointT& p = cloud[i];
    if (!finitePoint(p) || !std::isfinite(p.intensity))
      continue;
    valid.push_back({p.x, p.y, p.z, i});
    label_of.push_back(p.intensity);
  }
  if (valid.empty())
    return grid;

  std::vector<float> labels = label_of;
  std::sort(labels.begin(), labels.end());
  labels.erase(std::unique(labels.begin(), labels.end()), labels.end());
  const std::size_t n_labels = labels.size();
  std::vector<std::uint32_t> label_id(valid.size());
  std::vector<std::size_t> label_count(n_labels, 0);
  std::vector<Eigen::Vector3d> lo(n_labels, Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()));
  std::vector<Eigen::Vector3d> hi(n_labels, Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity()));
  for (std::size_t k = 0; k < valid.size(); ++k)
  {
    const auto l = static_cast<std::uint32_t>(std::lower_bound(labels.begin(), labels.end(), label_of[k]) - labels.begin());
    label_id[k] = l;
    ++label_count[l];
    const Eigen::Vector3d p(valid[k].x, valid[k].y, valid[k].z);
    lo[l] = lo[l].cwiseMin(p);
    hi[l] = hi[l].cwiseMax(p);
  }

  // The cell size: r, grown slightly so that two points within r are at most one cell apart along each
  // axis despite rounding, and grown further where the label's share of the cell budget requires it.
  grid->labels.resize(n_labels);
  for (std::size_t l = 0; l < n_labels; ++l)
  {
    LabelGrid& g = grid->labels[l];
    g.label = labels[l];
    g.ox = lo[l].x();
    g.oy = lo[l].y();
    g.oz = lo[l].z();
    const double share = static_cast<double>(LabelledGridSearch::kMaxCells) * static_cast<double>(label_count[l]) /
                         static_cast<double>(valid.size());
    const double cap = std::max(share, static_cast<double>(LabelledGridSearch::kMinCellsPerLabel));
    const Eigen::Vector3d extent = hi[l] - lo[l];
    double cell = radius * (1.0 + 1e-6);
    Eigen::Vector3d dims;
    for (;;)
    {
      dims = (extent / cell).array().floor() + 1.0;
      const double cells = dims.prod();
      if (cells <= cap)
        break;
      cell *= std::max(std::cbrt(cells / cap), 1.0 + 1e-3);
    }
    g.cell = cell;
    g.inv = 1.0 / cell;
    // Recomputed with the query's expression, so the box's maximum corner falls in the last cell.
    g.nx = static_cast<int>(cellCoordinate(static_cast<float>(hi[l].x()), g.ox, g.inv)) + 1;
    g.ny = static_cast<int>(cellCoordinate(static_cast<float>(hi[l].y()), g.oy, g.inv)) + 1;
    g.nz = static_cast<int>(cellCoordinate(static_cast<float>(hi[l].z()), g.oz, g.inv)) + 1;
    g.start.assign(static_cast<std::size_t>(g.nx) * g.ny * g.nz + 1, 0);
    g.points.resize(label_count[l]);
  }

  // Counting sort of the points into their cells.
  std::vector<std::uint32_t> cell_of(valid.size());
  for (std::size_t k = 0; k < valid.size(); ++k)
  {
    LabelGrid& g = grid->labels[label_id[k]];
    const int ix = std::clamp(static_cast<int>(cellCoordinate(valid[k].x, g.ox, g.inv)), 0, g.nx - 1);
    const int iy = std::clamp(static_cast<int>(cellCoordinate(valid[k].y, g.oy, g.inv)), 0, g.ny - 1);
    const int iz = std::clamp(static_cast<int>(cellCoordinate(valid[k].z, g.oz, g.inv)), 0, g.nz - 1);
    const std::size_t c = (static_cast<std::size_t>(iz) * g.ny + iy) * g.nx + ix;
    cell_of[k] = static_cast<std::uint32_t>(c);
    ++g.start[c + 1];
  }
  std::vector<std::vector<std::uint32_t>> cursor(n_labels);
  for (std::size_t l = 0; l < n_labels; ++l)
  {
    LabelGrid& g = grid->labels[l];
    for (std::size_t c = 1; c < g.start.size(); ++c)
      g.start[c] += g.start[c - 1];
    cursor[l].assign(g.start.begin(), g.start.end() - 1);
  }
  for (std::size_t k = 0; k < valid.size(); ++k)
  {
    const std::uint32_t l = label_id[k];
    grid->labels[l].points[cursor[l][cell_of[k]]++] = valid[k];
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
  if (!grid || (g && radius > g->cell))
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
