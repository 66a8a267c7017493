#include "labelled_kd_search.h"

#include "point_kd_tree.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

namespace virtual_sensor_calibration
{
namespace
{
using PointT = LabelledKdSearch::PointT;

bool validPoint(const PointT& p)
{
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z) && std::isfinite(p.intensity);
}

void setNone(SearchIndices& k_indices, std::vector<float>& k_sqr_distances)
{
  k_indices.assign(1, 0);
  k_sqr_distances.assign(1, std::numeric_limits<float>::max());
}

// The tree's result sets (point_kd_tree.h): the tree offers a point only when its squared distance is below
// worstDist(), and prunes every branch whose box is farther than that.

// The nearest point below a bound (the bound shrinks to the best distance found).
struct NearestBelow
{
  explicit NearestBelow(float bound_sq) : best(bound_sq) {}
  float worstDist() const { return best; }
  bool full() const { return found; }
  std::size_t size() const { return found ? 1 : 0; }
  template <typename I>
  bool addPoint(float d_sq, I i)
  {
    if (d_sq < best)
    {
      best = d_sq;
      index = static_cast<std::size_t>(i);
      found = true;
    }
    return true;
  }
  float best;
  std::size_t index = 0;
  bool found = false;
};

// Every point below a fixed bound.
struct AllBelow
{
  explicit AllBelow(float bound_sq) : bound(bound_sq) {}
  float worstDist() const { return bound; }
  bool full() const { return true; }
  std::size_t size() const { return hits.size(); }
  template <typename I>
  bool addPoint(float d_sq, I i)
  {
    hits.emplace_back(d_sq, static_cast<std::size_t>(i));
    return true;
  }
  float bound;
  std::vector<std::pair<float, std::size_t>> hits;
};

// The k nearest points below a bound, nearest first (k is small: insertion into a sorted array).
struct KNearestBelow
{
  KNearestBelow(std::size_t k_, float bound_sq) : k(k_), bound(bound_sq) {}
  float worstDist() const { return hits.size() == k ? hits.back().first : bound; }
  bool full() const { return hits.size() == k; }
  std::size_t size() const { return hits.size(); }
  template <typename I>
  bool addPoint(float d_sq, I i)
  {
    const std::pair<float, std::size_t> hit(d_sq, static_cast<std::size_t>(i));
    hits.insert(std::upper_bound(hits.begin(), hits.end(), hit), hit);
    if (hits.size() > k)
      hits.pop_back();
    return true;
  }
  std::size_t k;
  float bound;
  std::vector<std::pair<float, std::size_t>> hits;
};

// A squared bound that admits distances equal to r * r (the tree offers only those strictly below).
float boundAbove(double r)
{
  if (!(r > 0.0) || !std::isfinite(r))
    return std::numeric_limits<float>::max();
  return std::nextafter(static_cast<float>(r * r), std::numeric_limits<float>::infinity());
}
}  // namespace

// One label's points (x, y, z, metres, contiguous) and their indices in the input cloud, with its KD-tree.
struct LabelledKdSearch::LabelTree
{
  float label = 0.0f;
  std::vector<float> xyz;
  std::vector<SearchIndex> cloud_index;
  std::unique_ptr<PointKdTree> tree;

  void build() { tree.reset(new PointKdTree(xyz.data(), cloud_index.size())); }
};

LabelledKdSearch::LabelledKdSearch(double radius) : Base(false)
{
  setSearchRadius(radius);
}

LabelledKdSearch::~LabelledKdSearch() = default;

void LabelledKdSearch::setInputCloud(const PointCloudConstPtr& cloud, const IndicesConstPtr& indices)
{
  input_ = cloud;
  indices_ = indices;
  trees_.clear();
  if (!cloud)
    return;
  const std::size_t n = indices ? indices->size() : cloud->size();
  for (std::size_t k = 0; k < n; ++k)
  {
    const SearchIndex i = indices ? (*indices)[k] : static_cast<SearchIndex>(k);
    const PointT& p = (*cloud)[static_cast<std::size_t>(i)];
    if (!validPoint(p))
      continue;
    auto it = std::find_if(trees_.begin(), trees_.end(),
                           [&p](const std::unique_ptr<LabelTree>& t) { return t->label == p.intensity; });
    if (it == trees_.end())
    {
      trees_.emplace_back(new LabelTree);
      trees_.back()->label = p.intensity;
      it = trees_.end() - 1;
    }
    (*it)->xyz.insert((*it)->xyz.end(), {p.x, p.y, p.z});
    (*it)->cloud_index.push_back(i);
  }
  for (auto& t : trees_)
    t->build();
}

void LabelledKdSearch::setSearchRadius(double r)
{
  radius_ = std::isfinite(r) && r > 0.0 ? r : 0.0;
}

std::size_t LabelledKdSearch::labelCount() const
{
  return trees_.size();
}

const LabelledKdSearch::LabelTree* LabelledKdSearch::treeOf(float label) const
{
  for (const auto& t : trees_)
    if (t->label == label)
      return t.get();
  return nullptr;
}

int LabelledKdSearch::nearestKSearch(const PointT& point, int k, SearchIndices& k_indices,
                                     std::vector<float>& k_sqr_distances) const
{
  if (k <= 0)
  {
    k_indices.clear();
    k_sqr_distances.clear();
    return 0;
  }
  const LabelTree* t = validPoint(point) ? treeOf(point.intensity) : nullptr;
  if (!t)
  {
    setNone(k_indices, k_sqr_distances);
    return 0;
  }
  const float query[3] = {point.x, point.y, point.z};
  const float bound = boundAbove(radius_);
  if (k == 1)
  {
    NearestBelow result(bound);
    t->tree->findNeighbors(result, query);
    if (!result.found)
    {
      setNone(k_indices, k_sqr_distances);
      return 0;
    }
    k_indices.assign(1, t->cloud_index[result.index]);
    k_sqr_distances.assign(1, result.best);
    return 1;
  }
  KNearestBelow result(static_cast<std::size_t>(k), bound);
  t->tree->findNeighbors(result, query);
  if (result.hits.empty())
  {
    setNone(k_indices, k_sqr_distances);
    return 0;
  }
  k_indices.resize(result.hits.size());
  k_sqr_distances.resize(result.hits.size());
  for (std::size_t i = 0; i < result.hits.size(); ++i)
  {
    k_sqr_distances[i] = result.hits[i].first;
    k_indices[i] = t->cloud_index[result.hits[i].second];
  }
  return static_cast<int>(result.hits.size());
}

int LabelledKdSearch::radiusSearch(const PointT& point, double radius, SearchIndices& k_indices,
                                   std::vector<float>& k_sqr_distances, unsigned int max_nn) const
{
  k_indices.clear();
  k_sqr_distances.clear();
  const LabelTree* t = validPoint(point) ? treeOf(point.intensity) : nullptr;
  if (!t || !(radius >= 0.0) || !std::isfinite(radius))
    return 0;
  const float query[3] = {point.x, point.y, point.z};
  const float r2 = static_cast<float>(radius * radius);
  AllBelow result(std::nextafter(r2, std::numeric_limits<float>::infinity()));
  t->tree->findNeighbors(result, query);
  auto& hits = result.hits;
  if (sorted_results_ || (max_nn > 0 && hits.size() > max_nn))
  {
    std::sort(hits.begin(), hits.end());
    if (max_nn > 0 && hits.size() > max_nn)
      hits.resize(max_nn);
  }
  k_indices.reserve(hits.size());
  k_sqr_distances.reserve(hits.size());
  for (const auto& h : hits)
  {
    k_indices.push_back(t->cloud_index[h.second]);
    k_sqr_distances.push_back(h.first);
  }
  return static_cast<int>(k_indices.size());
}

}  // namespace virtual_sensor_calibration
