// A static KD-tree over 3-D points (metres, float), for the labelled neighbour search of the registration
// (labelled_kd_search.h). Its search takes a result set: the nearest, the k nearest, or all within a bound.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace virtual_sensor_calibration
{
/// Built once over n points; then `findNeighbors(result, query)` offers result.addPoint(d_sq, i) every point i
/// whose squared distance d_sq to the query is below result.worstDist() at the time, and skips every cell whose
/// box is no nearer than that. i is the point's index in the array given to the constructor.
///
/// The cells split at the median of their widest axis, down to at most kLeafSize points, and each keeps the
/// extent of its two halves along that axis: the distance to a cell is then summed axis by axis as the search
/// goes down (the incremental distance of Arya and Mount), not taken from the split plane alone.
class PointKdTree
{
public:
  static constexpr std::uint32_t kLeafSize = 10;

  /// `xyz`: n points, x y z each; copied, in the tree's leaf order.
  PointKdTree(const float* xyz, std::size_t n);

  template <class Result>
  void findNeighbors(Result& result, const float* query) const
  {
    if (nodes_.empty())
      return;
    std::array<float, 3> offset{};  // the query's distance to the root box, axis by axis
    float box_sq = 0.0f;
    for (int d = 0; d < 3; ++d)
    {
      if (query[d] < lo_[d])
        offset[d] = lo_[d] - query[d];
      else if (query[d] > hi_[d])
        offset[d] = query[d] - hi_[d];
      box_sq += offset[d] * offset[d];
    }
    search(result, query, 0, box_sq, offset);
  }

private:
  struct Node
  {
    // A leaf: points [first, first + count) of the leaf order; count 0: an inner node.
    std::uint32_t first = 0, count = 0;
    // An inner node: its axis, the largest coordinate of its lower half and the smallest of its upper half
    // along it, and its upper half's node (the lower one follows it).
    std::uint32_t axis = 0, upper = 0;
    float lower_max = 0.0f, upper_min = 0.0f;
  };

  std::uint32_t build(std::uint32_t first, std::uint32_t count, std::vector<std::uint32_t>& order,
                      const float* xyz);

  template <class Result>
  void search(Result& result, const float* q, std::uint32_t at, float box_sq, std::array<float, 3>& offset) const
  {
    const Node& node = nodes_[at];
    if (node.count > 0)
    {
      const float* p = &xyz_[3 * static_cast<std::size_t>(node.first)];
      for (std::uint32_t k = 0; k < node.count; ++k, p += 3)
      {
        const float dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
        const float d_sq = dx * dx + dy * dy + dz * dz;
        if (d_sq < result.worstDist())
          result.addPoint(d_sq, index_[node.first + k]);
      }
      return;
    }
    const std::uint32_t a = node.axis;
    const float below = q[a] - node.lower_max;  // > 0: the query is past the lower half's extent
    const float above = node.upper_min - q[a];  // > 0: the query is short of the upper half's extent
    const bool lower_first = below < above;
    const std::uint32_t near = lower_first ? at + 1 : node.upper, far = lower_first ? node.upper : at + 1;
    search(result, q, near, box_sq, offset);
    // The far half's box: the query's offset along this axis is its gap to that half's extent.
    const float gap = lower_first ? above : below;
    const float old = offset[a];
    const float now = gap > 0.0f ? gap : 0.0f;
    const float far_sq = box_sq - old * old + now * now;
    if (far_sq < result.worstDist())
    {
      offset[a] = now;
      search(result, q, far, far_sq, offset);
      offset[a] = old;
    }
  }

  std::vector<float> xyz_;              // the points in leaf order
  std::vector<std::uint32_t> index_;    // each one's index in the constructor's array
  std::vector<Node> nodes_;             // the root first; an inner node's lower half right after it
  std::array<float, 3> lo_{}, hi_{};    // the root box
};

}  // namespace virtual_sensor_calibration
