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

namespace
{
// PCL compares a float distance with the double threshold: the same as with the smallest float not below it.
float floatLimit(double threshold)
{
  float limit = static_cast<float>(threshold);
  if (static_cast<double>(limit) < threshold)
    limit = std::nextafter(limit, std::numeric_limits<float>::infinity());
  return limit;
}
}  // namespace

// PCL's distance is Eigen's dot product of (a, b, c, d) with (x, y, z, 1), the products summed as
// (a x + c z) + (b y + d).
float TablePlaneModel::distance(const Eigen::VectorXf& c, std::size_t i) const
{
  return std::abs((c[0] * x_[i] + c[2] * z_[i]) + (c[1] * y_[i] + c[3]));
}

template <typename Inside>
void TablePlaneModel::forEachBlock(const Eigen::VectorXf& c, float limit, Inside&& inside) const
{
  const std::size_t n = x_.size();
  std::size_t i = 0;
#if defined(__SSE2__)
  const __m128 a = _mm_set1_ps(c[0]), b = _mm_set1_ps(c[1]), cz = _mm_set1_ps(c[2]), d = _mm_set1_ps(c[3]);
  const __m128 below = _mm_set1_ps(limit), sign = _mm_set1_ps(-0.0f);
  for (; i + 4 <= n; i += 4)
  {
    const __m128 x = _mm_loadu_ps(&x_[i]), y = _mm_loadu_ps(&y_[i]), z = _mm_loadu_ps(&z_[i]);
    const __m128 dist = _mm_add_ps(_mm_add_ps(_mm_mul_ps(a, x), _mm_mul_ps(cz, z)), _mm_add_ps(_mm_mul_ps(b, y), d));
    inside(i, static_cast<unsigned>(_mm_movemask_ps(_mm_cmplt_ps(_mm_andnot_ps(sign, dist), below))));
  }
#endif
  for (; i < n; ++i)
    inside(i, distance(c, i) < limit ? 1u : 0u);
}

auto TablePlaneModel::countWithinDistance(const Eigen::VectorXf& c, double threshold) const
    -> decltype(std::declval<const Base&>().countWithinDistance(c, threshold))
{
  using Count = decltype(std::declval<const Base&>().countWithinDistance(c, threshold));
  if (c.size() != 4 || !isModelValid(c))
    return 0;
  std::size_t count = 0;
  forEachBlock(c, floatLimit(threshold), [&](std::size_t, unsigned mask) {
    count += static_cast<std::size_t>(__builtin_popcount(mask));
  });
  return static_cast<Count>(count);
}

void TablePlaneModel::selectWithinDistance(const Eigen::VectorXf& c, double threshold, std::vector<int>& inliers)
{
  inliers.clear();
  error_sqr_dists_.clear();
  if (c.size() != 4 || !isModelValid(c))
    return;
  forEachBlock(c, floatLimit(threshold), [&](std::size_t first, unsigned mask) {
    for (; mask; mask &= mask - 1)
    {
      const std::size_t i = first + static_cast<std::size_t>(__builtin_ctz(mask));
      inliers.push_back((*indices_)[i]);
      error_sqr_dists_.push_back(static_cast<double>(distance(c, i)));  // what PCL's plane model keeps there
    }
  });
}
}  // namespace virtual_sensor_calibration
