#include "point_kd_tree.h"

#include <algorithm>
#include <limits>
#include <numeric>

namespace virtual_sensor_calibration
{
PointKdTree::PointKdTree(const float* xyz, std::size_t n)
{
  if (n == 0)
    return;
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  nodes_.reserve(2 * (n / kLeafSize + 1));
  build(0, static_cast<std::uint32_t>(n), order, xyz);
  xyz_.resize(3 * n);
  index_ = std::move(order);
  for (std::size_t k = 0; k < n; ++k)
    std::copy_n(&xyz[3 * static_cast<std::size_t>(index_[k])], 3, &xyz_[3 * k]);
  lo_.fill(std::numeric_limits<float>::max());
  hi_.fill(std::numeric_limits<float>::lowest());
  for (std::size_t k = 0; k < n; ++k)
    for (int d = 0; d < 3; ++d)
    {
      lo_[d] = std::min(lo_[d], xyz_[3 * k + d]);
      hi_[d] = std::max(hi_[d], xyz_[3 * k + d]);
    }
}

std::uint32_t PointKdTree::build(std::uint32_t first, std::uint32_t count, std::vector<std::uint32_t>& order,
                                 const float* xyz)
{
  const std::uint32_t at = static_cast<std::uint32_t>(nodes_.size());
  nodes_.emplace_back();
  const auto begin = order.begin() + first, end = begin + count;
  auto coordinate = [xyz](std::uint32_t i, std::uint32_t d) { return xyz[3 * static_cast<std::size_t>(i) + d]; };
  if (count <= kLeafSize)
  {
    nodes_[at].first = first;
    nodes_[at].count = count;
    return at;
  }
  // The widest axis of the cell's points.
  std::array<float, 3> lo, hi;
  lo.fill(std::numeric_limits<float>::max());
  hi.fill(std::numeric_limits<float>::lowest());
  for (auto it = begin; it != end; ++it)
    for (std::uint32_t d = 0; d < 3; ++d)
    {
      lo[d] = std::min(lo[d], coordinate(*it, d));
      hi[d] = std::max(hi[d], coordinate(*it, d));
    }
  std::uint32_t axis = 0;
  for (std::uint32_t d = 1; d < 3; ++d)
    if (hi[d] - lo[d] > hi[axis] - lo[axis])
      axis = d;
  // The lower half: the points before the median along it, no greater than any of the upper half.
  const std::uint32_t half = count / 2;
  std::nth_element(begin, begin + half, end,
                   [&](std::uint32_t a, std::uint32_t b) { return coordinate(a, axis) < coordinate(b, axis); });
  float lower_max = std::numeric_limits<float>::lowest(), upper_min = std::numeric_limits<float>::max();
  for (auto it = begin; it != begin + half; ++it)
    lower_max = std::max(lower_max, coordinate(*it, axis));
  for (auto it = begin + half; it != end; ++it)
    upper_min = std::min(upper_min, coordinate(*it, axis));
  build(first, half, order, xyz);
  const std::uint32_t upper = build(first + half, count - half, order, xyz);
  Node& node = nodes_[at];  // after the children: nodes_ may have moved
  node.axis = axis;
  node.upper = upper;
  node.lower_max = lower_max;
  node.upper_min = upper_min;
  return at;
}

}  // namespace virtual_sensor_calibration
