// Internal (not installed): the table plane's RANSAC model.
#pragma once

#include <pcl/point_types.h>
#include <pcl/sample_consensus/sac_model_perpendicular_plane.h>

#include <vector>

namespace virtual_sensor_calibration
{
/// PCL's model of a plane perpendicular to an axis, whose inlier count (most of a RANSAC trial's time) runs over
/// the coordinates stored apart, four points at a time. Each point's distance is PCL's own sum in PCL's order, so
/// the counts, and with them the trials RANSAC keeps, are those of pcl::SampleConsensusModelPerpendicularPlane.
class TablePlaneModel : public pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>
{
public:
  using Base = pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>;
  /// Over all the points of `cloud`, which must stay alive and unchanged while the model is used.
  explicit TablePlaneModel(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud);

  // The return type is PCL's, which changed from int (1.10) to std::size_t (1.11).
  auto countWithinDistance(const Eigen::VectorXf& model_coefficients, double threshold) const
      -> decltype(std::declval<const Base&>().countWithinDistance(model_coefficients, threshold)) override;

private:
  std::vector<float> x_, y_, z_;
};
}  // namespace virtual_sensor_calibration
