#include "plane_model.h"

#include <cmath>
#include <limits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace virtual_sensor_calibration
{
TablePlaneModel::TablePlaneModel(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud) : Base(cloud, false)
{
  x_.reserve(cloud->size());
  y_.reserve(cloud->size());
  z_.reserve(cloud->size());
  for (const auto i : *indices_)
  {
    const auto& p = (*cloud)[static_cast<std::size_t>(i)];
    x_.push_back(p.x);
    y_.push_back(p.y);
    z_.push_back(p.z);
  }
}

auto TablePlaneModel::countWithinDistance(const Eigen::VectorXf& c, double threshold) const
    -> decltype(std::declval<const Base&>().countWithinDistance(c, threshold))
{
  using Count = decltype(std::declval<const Base&>().countWithinDistance(c, threshold));
  if (c.size() != 4 || !isModelValid(c))
    return 0;
  // PCL compares a float distance with the double threshold: the same as with the smallest float not below it.
  float limit = static_cast<float>(threshold);
  if (static_cast<double>(limit) < threshold)
    limit = std::nextafter(limit, std::numeric_limits<float>::infinity());
  const float a = c[0], b = c[1], cz = c[2], d = c[3];
  const std::size_t n = x_.size();
  std::size_t i = 0, count = 0;
  // PCL's distance is Eigen's dot product of (a, b, c, d) with (x, y, z, 1): the products summed as
  // (a x + c z) + (b y + d).
#if defined(__SSE2__)
  const __m128 va = _mm_set1_ps(a), vb = _mm_set1_ps(b), vc = _mm_set1_ps(cz), vd = _mm_set1_ps(d);
  const __m128 vlimit = _mm_set1_ps(limit), sign = _mm_set1_ps(-0.0f);
  __m128i counts = _mm_setzero_si128();  // minus the inliers of each lane
  for (; i + 4 <= n; i += 4)
  {
    const __m128 x = _mm_loadu_ps(&x_[i]), y = _mm_loadu_ps(&y_[i]), z = _mm_loadu_ps(&z_[i]);
    const __m128 dist = _mm_add_ps(_mm_add_ps(_mm_mul_ps(va, x), _mm_mul_ps(vc, z)), _mm_add_ps(_mm_mul_ps(vb, y), vd));
    counts = _mm_add_epi32(counts, _mm_castps_si128(_mm_cmplt_ps(_mm_andnot_ps(sign, dist), vlimit)));
  }
  alignas(16) std::int32_t lanes[4];
  _mm_store_si128(reinterpret_cast<__m128i*>(lanes), counts);
  count = static_cast<std::size_t>(-(static_cast<std::int64_t>(lanes[0]) + lanes[1] + lanes[2] + lanes[3]));
#endif
  for (; i < n; ++i)
    count += std::abs((a * x_[i] + cz * z_[i]) + (b * y_[i] + d)) < limit;
  return static_cast<Count>(count);
}
}  // namespace virtual_sensor_calibration
