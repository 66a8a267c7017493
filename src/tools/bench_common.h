// Helpers shared by the bench's suites: quantiles, the levels' initial guesses (DESIGN.md), random robot poses
// and cameras.
#pragma once

#include "virtual_sensor_calibration/common.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <string>
#include <utility>
#include <random>
#include <vector>

namespace virtual_sensor_calibration
{
namespace tools
{
/// A trial succeeds within these of the truth.
constexpr double kSuccessMm = 5.0;
constexpr double kSuccessDeg = 0.5;

struct Errors
{
  double t_mm = 0.0;
  double r_deg = 0.0;
  bool success() const { return t_mm < kSuccessMm && r_deg < kSuccessDeg; }
};

inline Errors poseErrors(const Eigen::Isometry3d& T_est, const Eigen::Isometry3d& T_true)
{
  return {(T_est.translation() - T_true.translation()).norm() * 1e3,
          rotationAngleRad(T_est.linear(), T_true.linear()) * kRadToDeg};
}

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

inline const std::map<std::string, std::pair<double, double>> kJointRanges = {
    {"joint_s", {-1.5, 1.5}}, {"joint_l", {-0.6, 0.7}}, {"joint_e", {-1.5, 1.5}}, {"joint_u", {-0.6, 1.2}},
    {"joint_r", {-1.5, 1.5}}, {"joint_b", {-1.2, 1.2}}, {"joint_t", {-1.5, 1.5}}};

/// A random pose of the arm, above the table (other robots' joints: +-0.5 rad).
inline JointPositions randomJoints(const std::vector<std::string>& names, std::mt19937& rng)
{
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  JointPositions joints;
  for (const auto& n : names)
  {
    const auto it = kJointRanges.find(n);
    const auto r = it == kJointRanges.end() ? std::make_pair(-0.5, 0.5) : it->second;
    joints[n] = r.first + (r.second - r.first) * unit(rng);
  }
  return joints;
}

/// The camera 1.0 to 2.5 m from the robot, in front of it, looking at it (its optical frame in the base frame).
inline Eigen::Isometry3d randomCamera(std::mt19937& rng, double& distance)
{
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  distance = 1.0 + 1.5 * unit(rng);
  const double azimuth = (-60.0 + 120.0 * unit(rng)) * kDegToRad;
  const double elevation = (5.0 + 30.0 * unit(rng)) * kDegToRad;
  const Eigen::Vector3d target(0.15, 0.0, 0.35);
  const Eigen::Vector3d eye = target + distance * Eigen::Vector3d(std::cos(elevation) * std::cos(azimuth),
                                                                  std::cos(elevation) * std::sin(azimuth),
                                                                  std::sin(elevation));
  return lookAtOptical(eye, target);
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
