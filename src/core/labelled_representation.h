// What every labelled search of the registration shares: PCL's index types and the labelled point representation
// (registration clouds are pcl::PointXYZINormal whose `intensity` holds the frame label).
#pragma once

#include <pcl/pcl_config.h>
#include <pcl/point_representation.h>
#include <pcl/point_types.h>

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
/// the point representation of PCL's labelled kd-tree (makeLabelledTree without `grid`), so that frames never
/// share neighbours.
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

}  // namespace virtual_sensor_calibration
