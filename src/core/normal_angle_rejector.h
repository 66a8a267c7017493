// ICP's rejection of correspondences whose normals differ by more than an angle.
#pragma once

#include "pipeline.h"

#include <pcl/registration/correspondence_estimation.h>
#include <pcl/registration/correspondence_rejection.h>

#include <utility>

namespace virtual_sensor_calibration
{
// Keeps a correspondence whose normals' dot product is above a threshold, as PCL's CorrespondenceRejectorSurfaceNormal
// does (the same product, in float, compared as a double), but without its copies: that one takes the clouds as
// PCLPointCloud2 blobs, so ICP converts the whole moved source to a blob, and the rejector converts it back, on every
// iteration. These points carry their normals: this one reads them where the correspondence estimation has them (the
// source as ICP has moved it, normals turned with it, and the target).
class NormalAngleRejector : public pcl::registration::CorrespondenceRejector
{
public:
  using Estimation = pcl::registration::CorrespondenceEstimation<RegPoint, RegPoint, float>;
  NormalAngleRejector(Estimation::Ptr estimation, double cosine_threshold)
    : estimation_(std::move(estimation)), threshold_(cosine_threshold)
  {
    rejection_name_ = "NormalAngleRejector";
  }

  // In place where both are the same list.
  void getRemainingCorrespondences(const pcl::Correspondences& original, pcl::Correspondences& remaining) override
  {
    const RegCloud& source = *estimation_->getInputSource();
    const RegCloud& target = *estimation_->getInputTarget();
    std::size_t kept = 0;
    remaining.resize(original.size());
    for (std::size_t i = 0; i < original.size(); ++i)
    {
      const RegPoint& a = source[static_cast<std::size_t>(original[i].index_query)];
      const RegPoint& b = target[static_cast<std::size_t>(original[i].index_match)];
      if (static_cast<double>((a.normal[0] * b.normal[0]) + (a.normal[1] * b.normal[1]) + (a.normal[2] * b.normal[2])) >
          threshold_)
        remaining[kept++] = original[i];
    }
    remaining.resize(kept);
  }

private:
  void applyRejection(pcl::Correspondences& correspondences) override
  {
    getRemainingCorrespondences(*input_correspondences_, correspondences);
  }

  Estimation::Ptr estimation_;
  double threshold_;
};
}  // namespace virtual_sensor_calibration
