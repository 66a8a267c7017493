// ICP's nearest-neighbour correspondences, searched on several threads.
#pragma once

#include "pipeline.h"
#include "virtual_sensor_calibration/core/common.h"

#include <pcl/registration/correspondence_estimation.h>

#include <algorithm>
#include <vector>

namespace virtual_sensor_calibration
{
// PCL's CorrespondenceEstimation (each source point's nearest target point, kept when within the maximum distance),
// with the source points cut into contiguous parts that `threads` threads search at once. The parts are put
// together in order, so the correspondences are those of PCL's serial search, in the same order. The search method
// must answer concurrent queries (LabelledKdSearch does; so does PCL's kd-tree).
class ParallelCorrespondenceEstimation : public pcl::registration::CorrespondenceEstimation<RegPoint, RegPoint, float>
{
public:
  using Base = pcl::registration::CorrespondenceEstimation<RegPoint, RegPoint, float>;
  using Ptr = pcl::shared_ptr<ParallelCorrespondenceEstimation>;

  explicit ParallelCorrespondenceEstimation(int threads = 1) : threads_(std::max(1, threads))
  {
    corr_name_ = "ParallelCorrespondenceEstimation";
  }

  void determineCorrespondences(pcl::Correspondences& correspondences, double max_distance) override
  {
    // Below this many source points a part, the threads' start costs more than the search they share.
    constexpr std::size_t kPointsPerPart = 256;
    if (threads_ == 1 || !indices_ || indices_->size() < 2 * kPointsPerPart)
    {
      Base::determineCorrespondences(correspondences, max_distance);
      return;
    }
    if (!initCompute())
      return;
    const double max_dist_sqr = max_distance * max_distance;
    const std::size_t n = indices_->size();
    // A few parts a thread, so that a thread whose parts end early takes over the others' remaining ones.
    const std::size_t parts = std::min(n / kPointsPerPart, static_cast<std::size_t>(4 * threads_));
    std::vector<pcl::Correspondences> found(parts);
    parallelFor(parts, threads_, [&](std::size_t part) {
      pcl::Indices index(1);
      std::vector<float> distance(1);
      pcl::Correspondences& mine = found[part];
      const std::size_t begin = n * part / parts, end = n * (part + 1) / parts;
      mine.reserve(end - begin);
      for (std::size_t i = begin; i < end; ++i)
      {
        const auto idx = (*indices_)[i];
        tree_->nearestKSearch((*input_)[static_cast<std::size_t>(idx)], 1, index, distance);
        if (distance[0] > max_dist_sqr)
          continue;
        mine.emplace_back(idx, index[0], distance[0]);
      }
    });
    correspondences.clear();
    for (const auto& mine : found)
      correspondences.insert(correspondences.end(), mine.begin(), mine.end());
    deinitCompute();
  }

private:
  int threads_;
};
}  // namespace virtual_sensor_calibration
