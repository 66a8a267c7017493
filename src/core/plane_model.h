// Internal (not installed): the table plane's RANSAC model.
#pragma once

#include <pcl/point_types.h>
#include <pcl/sample_consensus/sac_model_perpendicular_plane.h>

#include <utility>
#include <vector>

namespace virtual_sensor_calibration
{
/// PCL's model of a plane perpendicular to an axis, whose inlier count (most of a RANSAC trial's time) and inlier
/// selection run over the coordinates stored apart, four points at a time. Each point's distance is PCL's own sum
/// in the order of Eigen's dot product of four floats (SSE and NEON both add the products as (p0 + p2) + (p1 + p3)),
/// without fused multiply-adds, so the counts and inliers, and with them the trials RANSAC keeps, are those of
/// pcl::SampleConsensusModelPerpendicularPlane (test_refinement checks it at the threshold).
class TablePlaneModel : public pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>
{
public:
  using Base = pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>;
  /// Over all the points of `cloud`, which must stay alive and unchanged while the model is used.
  explicit TablePlaneModel(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud);

  // The return type is PCL's, which changed from int (1.10) to std::size_t (1.11).
  auto countWithinDistance(const Eigen::VectorXf& model_coefficients, double threshold) const
      -> decltype(std::declval<const Base&>().countWithinDistance(model_coefficients, threshold)) override;
  void selectWithinDistance(const Eigen::VectorXf& model_coefficients, double threshold,
                            std::vector<int>& inliers) override;

private:
  float distance(const Eigen::VectorXf& model_coefficients, std::size_t i) const;
  /// inside(first, mask) for each block of points from `first`; bit k of mask: point first + k is nearer than limit.
  template <typename Inside>
  void forEachBlock(const Eigen::VectorXf& model_coefficients, float limit, Inside&& inside) const;

  std::vector<float> x_, y_, z_;
};
}  // namespace virtual_sensor_calibration
