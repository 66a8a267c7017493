// Helpers shared by the bench's suites: quantiles and the levels' initial guesses (DESIGN.md).
#pragma once

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <random>
#include <vector>

namespace virtual_sensor_calibration
{
namespace tools
{
/// Milliseconds of the steady clock since t0.
inline double msSince(std::chrono::steady_clock::time_point t0)
{
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

/// Linear-interpolated quantile, q in [0, 1]; 0 for no samples.
inline double quantile(std::vector<double> v, double q)
{
  if (v.empty())
    return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  const double frac = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - frac) + v[i + 1] * frac : v[i];
}

inline Eigen::Vector3d randomUnit(std::mt19937& rng)
{
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Vector3d v(g(rng), g(rng), g(rng));
  return v.normalized();
}

/// Moves the camera centre by exactly `distance_m` in a random direction and turns the camera by exactly
/// `angle_rad` about a random axis through its own centre.
inline Eigen::Isometry3d perturb(const Eigen::Isometry3d& T, double distance_m, double angle_rad, std::mt19937& rng)
{
  Eigen::Isometry3d out = T;
  out.translation() += distance_m * randomUnit(rng);
  out.linear() = Eigen::AngleAxisd(angle_rad, randomUnit(rng)).toRotationMatrix() * T.linear();
  return out;
}
}  // namespace tools
}  // namespace virtual_sensor_calibration
