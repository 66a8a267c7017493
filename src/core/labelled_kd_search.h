// A nearest-neighbour search over a labelled registration target (pcl::PointXYZINormal whose `intensity`
// holds the frame label), for the "nearest point of the same label within r" question of ICP: one KD-tree
// (point_kd_tree.h) per label.
#pragma once

#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include "labelled_representation.h"

#include <memory>
#include <vector>

namespace virtual_sensor_calibration
{
/// Exact nearest-neighbour search, per label, for pcl::IterativeClosestPoint: a KD-tree over the x, y, z of each
/// label's points (metres). Points match only points with the same `intensity` (compared
/// exactly).
///
/// Derives from pcl::search::KdTree so that it can be given to `icp.setSearchMethodTarget(tree, true)`.
///
/// Usage: `setInputCloud(target)` builds the trees (O(n log n)); `setSearchRadius(r)` (metres) before each ICP
/// stage with r >= that stage's maximum correspondence distance bounds the nearest-neighbour search, which
/// lets the tree skip every branch farther than r.
///
/// Contract of nearestKSearch(point, k, ...):
///  - with a radius r set: the k nearest target points with the query's label within r (squared float distance
///    <= r * r), nearest first, and their squared distances; the return value is their count. With none,
///    k_indices = {0} and k_sqr_distances = {std::numeric_limits<float>::max()}, return value 0: PCL's
///    correspondence estimation reads distance[0] without looking at the return value and skips the point
///    when it exceeds the maximum correspondence distance; callers that check the return value see "no
///    neighbour". A consumer that needs neighbours farther than r (e.g. Registration::getFitnessScore, which
///    compares squared distances with its range) must select a large enough radius first.
///  - without a radius (radius <= 0, the initial state): the k nearest points of the query's label, at any
///    distance (the answer of the 4-D labelled kd-tree of makeLabelledTree(target, 0, false), except for a
///    label without points: none here, a point of another label, 1000 m per label away, there).
///  - query points with a non-finite coordinate or label have no neighbour.
///
/// radiusSearch(point, radius, ...): every point of the query's label within `radius` (sorted by distance if
/// getSortedResults(); at most max_nn of them if max_nn > 0, the nearest ones when sorted), whatever radius
/// setSearchRadius selected.
///
/// The by-index overloads of pcl::search::Search look the point up and call the point versions below, so they
/// follow the same rules. Points with non-finite x, y, z or label are left out. With indices given to
/// setInputCloud only those points are searched, and returned indices refer to the cloud (as with
/// pcl::KdTreeFLANN).
///
/// Thread safety: concurrent queries are safe; setInputCloud / setSearchRadius must not run concurrently with
/// queries.
class LabelledKdSearch : public pcl::search::KdTree<pcl::PointXYZINormal>
{
public:
  using PointT = pcl::PointXYZINormal;
  using Base = pcl::search::KdTree<PointT>;
  using PointCloud = Base::PointCloud;
  using PointCloudConstPtr = Base::PointCloudConstPtr;
  using IndicesConstPtr = pcl::search::Search<PointT>::IndicesConstPtr;
  using Ptr = pcl::shared_ptr<LabelledKdSearch>;
  using ConstPtr = pcl::shared_ptr<const LabelledKdSearch>;

  /// `radius` as for setSearchRadius (<= 0: none).
  explicit LabelledKdSearch(double radius = 0.0);
  ~LabelledKdSearch() override;

  LabelledKdSearch(const LabelledKdSearch&) = delete;
  LabelledKdSearch& operator=(const LabelledKdSearch&) = delete;

  /// Builds one KD-tree per label over the valid points of `cloud` (or of `indices`).
  void setInputCloud(const PointCloudConstPtr& cloud, const IndicesConstPtr& indices = IndicesConstPtr()) override;

  /// Bounds nearestKSearch to r metres (see the class comment); r <= 0 or non-finite: no bound.
  void setSearchRadius(double r);
  double getSearchRadius() const { return radius_; }

  /// Number of labels with a tree (for tests and diagnostics).
  std::size_t labelCount() const;

  using Base::nearestKSearch;
  using Base::radiusSearch;

  int nearestKSearch(const PointT& point, int k, SearchIndices& k_indices,
                     std::vector<float>& k_sqr_distances) const override;

  int radiusSearch(const PointT& point, double radius, SearchIndices& k_indices, std::vector<float>& k_sqr_distances,
                   unsigned int max_nn = 0) const override;

  struct LabelTree;  // defined in labelled_kd_search.cpp

private:
  const LabelTree* treeOf(float label) const;

  double radius_ = 0.0;
  std::vector<std::unique_ptr<LabelTree>> trees_;
};

}  // namespace virtual_sensor_calibration
