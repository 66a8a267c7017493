// A nearest-neighbour search over a labelled registration target (pcl::PointXYZINormal whose `intensity`
// holds the frame label) that answers the "nearest point of the same label within r" question of ICP with
// a uniform 3-D grid instead of a kd-tree.
#pragma once

#include <pcl/pcl_config.h>
#include <pcl/point_representation.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

namespace virtual_sensor_calibration
{
/// Index types of pcl::search::Search: pcl::Indices / pcl::index_t exist from PCL 1.11 on; PCL 1.10 uses
/// std::vector<int> and int (which is also what pcl::Indices is with PCL's default index size).
#if PCL_VERSION_COMPARE(>=, 1, 11, 0)
using SearchIndices = pcl::Indices;
using SearchIndex = pcl::index_t;
#else
using SearchIndices = std::vector<int>;
using SearchIndex = int;
#endif

/// x, y, z and the frame label (`intensity`), scaled so that points of different frames are metres apart:
/// the point representation of every labelled search, so that frames never share neighbours.
class LabelledRepresentation : public pcl::PointRepresentation<pcl::PointXYZINormal>
{
public:
  LabelledRepresentation()
  {
    nr_dimensions_ = 4;
    trivial_ = false;
  }
  void copyToFloatArray(const pcl::PointXYZINormal& p, float* out) const override
  {
    out[0] = p.x;
    out[1] = p.y;
    out[2] = p.z;
    out[3] = p.intensity * 1000.0f;
  }
};

/// Exact nearest-neighbour search within a radius, per label, for pcl::IterativeClosestPoint.
///
/// Derives from pcl::search::KdTree so that it can be given to `icp.setSearchMethodTarget(tree, true)`.
/// Points match only points with the same `intensity` (compared exactly), like the 4-D (x, y, z,
/// 1000 * intensity) kd-tree of makeLabelledTree.
///
/// Usage: `setInputCloud(target)` (stores the cloud, builds nothing), then `setSearchRadius(r)` before each
/// ICP stage with r >= that stage's maximum correspondence distance. The grid of a radius is built on the
/// first query after it is selected (O(points + cells), a fraction of a millisecond for a few thousand
/// points) and cached, so returning to a radius reuses it; setInputCloud drops the cache.
///
/// The grid: one uniform 3-D grid per label over that label's bounding box, dense cell array with the points
/// in counting-sort (CSR) order. Cells have the size r and a query looks at the 3 x 3 x 3 cells around its
/// own; where that leaves many points per cell (on average more than ~4 * 2^2 in the non-empty cells, e.g. a
/// dense surface at a wide radius) the cells are r / m instead (m <= 4) and the query looks m cells far.
/// Cells whose gap to the query exceeds the best distance so far are skipped.
///
/// Contract of nearestKSearch(point, 1, ...) with a radius set:
///  - if a target point with the query's label lies within r (squared float distance <= r * r), the
///    nearest such point is returned (ties arbitrary) with its squared distance, return value 1;
///  - otherwise k_indices = {0} and k_sqr_distances = {std::numeric_limits<float>::max()}, return value 0.
///    PCL's correspondence estimation reads distance[0] without looking at the return value and skips the
///    point when it exceeds the maximum correspondence distance; callers that check the return value see
///    "no neighbour". Consequently a consumer that needs neighbours farther than r (e.g.
///    Registration::getFitnessScore, which compares squared distances with its range) must select a
///    large enough radius first.
///  - query points with a non-finite coordinate or label have no neighbour.
///
/// k > 1, or no radius set (radius <= 0, the initial state), or radiusSearch with a radius beyond what the
/// current grid covers: answered exactly by a pcl::KdTreeFLANN with the labelled 4-D representation, built
/// lazily on first such use (so without setSearchRadius the class behaves like makeLabelledTree(target, 0)).
///
/// The by-index overloads of pcl::search::Search (nearestKSearch(index, ...), nearestKSearch(cloud, index, ...),
/// the batch versions, and the radiusSearch equivalents) look the point up and call the virtual point
/// versions below, so they follow the same rules.
///
/// Points with non-finite x, y, z or label are left out. With indices given to setInputCloud only those
/// points are searched, and returned indices refer to the cloud (as with pcl::KdTreeFLANN).
///
/// Memory: a grid has at most about kMaxCells cells in total over all labels (each label gets a share
/// proportional to its point count, at least kMinCellsPerLabel); where a label's bounding box would need
/// more, its cells are enlarged, which keeps the search exact (the cells looked at still cover the r-ball)
/// and only costs speed. At most kMaxCachedRadii grids are kept (the oldest is dropped).
///
/// Thread safety: concurrent queries are safe; setInputCloud / setSearchRadius must not run concurrently
/// with queries.
class LabelledGridSearch : public pcl::search::KdTree<pcl::PointXYZINormal>
{
public:
  using PointT = pcl::PointXYZINormal;
  using Base = pcl::search::KdTree<PointT>;
  using PointCloud = Base::PointCloud;
  using PointCloudConstPtr = Base::PointCloudConstPtr;
  using IndicesConstPtr = pcl::search::Search<PointT>::IndicesConstPtr;
  using Ptr = pcl::shared_ptr<LabelledGridSearch>;
  using ConstPtr = pcl::shared_ptr<const LabelledGridSearch>;

  static constexpr std::size_t kMaxCells = std::size_t(1) << 22;  ///< ~4.2M cells per grid (16 MiB)
  static constexpr std::size_t kMinCellsPerLabel = std::size_t(1) << 15;
  static constexpr std::size_t kMaxCachedRadii = 8;

  /// `radius` as for setSearchRadius (<= 0: none yet).
  explicit LabelledGridSearch(double radius = 0.0);
  ~LabelledGridSearch() override;

  LabelledGridSearch(const LabelledGridSearch&) = delete;
  LabelledGridSearch& operator=(const LabelledGridSearch&) = delete;

  /// Stores the cloud (and optional indices) and drops the cached grids; builds nothing.
  void setInputCloud(const PointCloudConstPtr& cloud, const IndicesConstPtr& indices = IndicesConstPtr()) override;

  /// Selects the search radius r (metres) of nearestKSearch: the grid with cells of size r (or larger, see
  /// above) is taken from the cache or built on the next query. r <= 0 or non-finite: no radius (the
  /// kd-tree fallback answers).
  void setSearchRadius(double r);
  double getSearchRadius() const { return radius_; }

  /// Number of grids currently cached (for tests and diagnostics).
  std::size_t cachedGridCount() const;
  /// Cell size of the current radius' grid for `label` (builds it if needed); 0 if none (no radius, no such label).
  double cellSize(float label) const;

  using Base::nearestKSearch;
  using Base::radiusSearch;

  int nearestKSearch(const PointT& point, int k, SearchIndices& k_indices,
                     std::vector<float>& k_sqr_distances) const override;

  /// All points of the query's label within `radius` (sorted by distance if getSortedResults(); at most
  /// max_nn of them if max_nn > 0, the nearest ones when sorted).
  int radiusSearch(const PointT& point, double radius, SearchIndices& k_indices, std::vector<float>& k_sqr_distances,
                   unsigned int max_nn = 0) const override;

  struct Grid;  // defined in grid_search.cpp

private:
  const Grid* activeGrid() const;
  bool ensureFallbackTree() const;  // false: no valid point

  double radius_ = 0.0;
  mutable std::mutex mutex_;
  mutable std::atomic<const Grid*> active_{nullptr};
  mutable std::vector<std::pair<double, std::shared_ptr<const Grid>>> cache_;  // oldest first
  mutable std::atomic<bool> fallback_ready_{false};
  mutable bool fallback_usable_ = false;
};

}  // namespace virtual_sensor_calibration
