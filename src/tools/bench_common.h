// Helpers shared by the bench's suites: quantiles, the levels' initial guesses (DESIGN.md), random robot poses
// and cameras, a level's samples and their JSON.
#pragma once

#include "tool_common.h"

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/frame_io.h"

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

/// The paper's mount, base_link -> kinect2_link at xyz (1.02, 0.30, 0.36), rpy (0, 0.175, pi): about 1 m in
/// front of the robot, facing it from above, tilted 10 deg down; moved by up to 5 cm and 3 deg, as a user
/// would place it.
inline Eigen::Isometry3d paperMountCamera(std::mt19937& rng, double& distance)
{
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d xyz(1.02 + 0.05 * u(rng), 0.30 + 0.05 * u(rng), 0.36 + 0.05 * u(rng));
  const Eigen::Vector3d rpy(0.0, 0.175 + 3.0 * kDegToRad * u(rng), M_PI + 3.0 * kDegToRad * u(rng));
  const Eigen::Isometry3d T = poseFromXyzRpy(xyz, rpy) * T_body_optical();
  distance = (T.translation() - Eigen::Vector3d(0.15, 0.0, 0.35)).norm();
  return T;
}

/// The pinhole model fitted from the organized cloud, as the calibrate tool does without --camera-info; the
/// nominal Kinect V2 intrinsics when the fit fails (counted in `failures`).
inline CameraIntrinsics intrinsicsFromCloud(const pcl::PointCloud<pcl::PointXYZ>& cloud, int& failures)
{
  const IntrinsicsFit fit = fitIntrinsicsFromCloud(cloud);
  if (fit.ok)
    return fit.intrinsics;
  ++failures;
  return CameraIntrinsics{};
}

/// The views of one camera as calibrate takes unorganized clouds without camera_info (bench --unorganized): each cloud's
/// usable points, unorganized, resolved together (IntrinsicsResolver::resolveViews); each of `clouds` becomes its image
/// where the points fill one, else the unorganized cloud. Returns the intrinsics.
inline CameraIntrinsics resolveAsUnorganized(std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr>& clouds)
{
  std::vector<std::string> names;
  for (auto& cloud : clouds)
  {
    pcl::PointCloud<pcl::PointXYZ>::Ptr loose(new pcl::PointCloud<pcl::PointXYZ>);
    for (const auto& p : *cloud)
      if (usablePoint(p))
        loose->push_back(p);
    loose->width = static_cast<std::uint32_t>(loose->size());
    loose->height = 1;
    cloud = loose;
    names.push_back("unorganized cloud " + std::to_string(names.size()));
  }
  IntrinsicsResolver resolver;
  return resolver.resolveViews(clouds, names).intrinsics;
}

/// Results of one pipeline at one level. Accepted: reported converged. Wrongly accepted: converged, yet
/// kSuccessMm or kSuccessDeg or more off.
struct Samples
{
  std::vector<double> t_mm, r_deg, total, fk, scan, pre, reg;
  std::vector<double> actual_over_predicted;  ///< translation error / predicted 1-sigma, where valid
  int success = 0, accepted = 0, wrongly_accepted = 0;

  Errors add(const CalibrationResult& r, const Eigen::Isometry3d& T_true)
  {
    const Errors e = poseErrors(r.T_base_camera, T_true);
    t_mm.push_back(e.t_mm);
    r_deg.push_back(e.r_deg);
    total.push_back(r.ms.total);
    fk.push_back(r.ms.forward_kinematics);
    scan.push_back(r.ms.virtual_scan);
    pre.push_back(r.ms.preprocess);
    reg.push_back(r.ms.registration);
    success += e.success() ? 1 : 0;
    accepted += r.converged ? 1 : 0;
    wrongly_accepted += (r.converged && !e.success()) ? 1 : 0;
    if (r.uncertainty.valid && r.uncertainty.translation_m > 0.0)
      actual_over_predicted.push_back(e.t_mm * 1e-3 / r.uncertainty.translation_m);
    return e;
  }
  int n() const { return static_cast<int>(t_mm.size()); }
  double rate(int count) const { return n() ? static_cast<double>(count) / n() : 0.0; }
};

/// {"median": ..., "p95": ...} of the samples.
inline Json medianP95(const std::vector<double>& v)
{
  Json j;
  j.add("median", quantile(v, 0.5)).add("p95", quantile(v, 0.95));
  return j;
}

/// The level object L of DESIGN.md's `bench --json`, with the keys added since.
inline Json levelJson(const Samples& s)
{
  Json ms;
  ms.add("total", quantile(s.total, 0.5))
      .add("forward_kinematics", quantile(s.fk, 0.5))
      .add("virtual_scan", quantile(s.scan, 0.5))
      .add("preprocess", quantile(s.pre, 0.5))
      .add("registration", quantile(s.reg, 0.5));
  Json l;
  l.add("trials", s.n())
      .add("success_rate", s.rate(s.success))
      .add("translation_mm", medianP95(s.t_mm))
      .add("rotation_deg", medianP95(s.r_deg))
      .add("ms", ms)
      .add("accepted_rate", s.rate(s.accepted))
      .add("wrongly_accepted_rate", s.rate(s.wrongly_accepted));
  if (!s.actual_over_predicted.empty())
    l.add("actual_over_predicted", medianP95(s.actual_over_predicted));
  // Every trial's errors and time, in trial order (for charts, e.g. scripts/plot_bench.py).
  Json each;
  each.add("translation_mm", s.t_mm).add("rotation_deg", s.r_deg).add("total_ms", s.total);
  l.add("per_trial", each);
  return l;
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
