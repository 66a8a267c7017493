// The last refinement: every real pixel of the robot is paired with the rendered model along its own ray
// (projective association), so the sensor's axial noise, its dominant noise, never changes which model point a
// pixel is paired with. Each pair counts by the inverse variance of its residual from the Kinect V2 noise model,
// taken at the model's (noise-free) normal.
#include "pipeline.h"

#include "virtual_sensor_calibration/kinect_simulator.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>

namespace virtual_sensor_calibration
{
namespace
{
constexpr double kLateralNoisePx = 0.5;  // Kinect V2: sub-pixel to about one pixel
constexpr double kModelNoiseMm = 0.5;    // the model's own discretisation
}  // namespace

double residualVarianceMm2(double z_m, double cos_theta, double fx)
{
  cos_theta = std::min(1.0, std::abs(cos_theta));
  const double axial_mm = 1e3 * kinectAxialSigma(z_m, std::acos(cos_theta));
  const double lateral_mm = 1e3 * kLateralNoisePx * z_m / fx;
  return cos_theta * cos_theta * axial_mm * axial_mm + (1.0 - cos_theta * cos_theta) * lateral_mm * lateral_mm +
         kModelNoiseMm * kModelNoiseMm;
}

void PlaneFit::add(const Eigen::Vector3d& source, const Eigen::Vector3d& target, const Eigen::Vector3d& normal,
                   double weight)
{
  const Eigen::Vector3d p = source - centre_;
  Eigen::Matrix<double, 6, 1> a;
  a.head<3>() = p.cross(normal);
  a.tail<3>() = normal;
  A_.noalias() += weight * a * a.transpose();
  b_.noalias() += weight * a * normal.dot(target - source);
  ++count_;
}

Eigen::Isometry3d PlaneFit::solve() const
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (count_ < 12)
    return T;
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(A_);
  if (ldlt.info() != Eigen::Success)
    return T;
  const Eigen::Matrix<double, 6, 1> x = ldlt.solve(b_);
  if (!x.allFinite())
    return T;
  const Eigen::Vector3d w = x.head<3>();
  if (w.norm() > 0.0)
    T.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
  // About the centre: p' = R (p - c) + c + t.
  T.translation() = centre_ + x.tail<3>() - T.linear() * centre_;
  return T;
}

ProjectiveOutcome refineProjective(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                   const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& K,
                                   const Eigen::Isometry3d& T_init, const RegistrationSettings& s)
{
  ProjectiveOutcome out;
  out.T_base_camera = T_init;
  std::vector<TriangleScene> scenes(frames.size());
  for (std::size_t f = 0; f < frames.size(); ++f)
    scenes[f].addRobot(model, posed[f]);
  DepthImage render;
  const int W = K.width, H = K.height;
  // The model is rendered on every stride-th pixel of the sensor in both directions: a camera whose pixel
  // (u, v) is the sensor's pixel (stride u, stride v) exactly. A quarter-resolution render counts the model's
  // pixels first, and the stride keeps about projective_max_points per frame.
  auto strided = [&](int stride) {
    CameraIntrinsics k = K;
    k.width = (W + stride - 1) / stride;
    k.height = (H + stride - 1) / stride;
    k.fx = K.fx / stride;
    k.fy = K.fy / stride;
    k.cx = K.cx / stride;
    k.cy = K.cy / stride;
    return k;
  };
  int model_pixels = 0;
  for (std::size_t f = 0; f < frames.size(); ++f)
  {
    renderDepth(scenes[f], strided(4), T_init, true, render);
    for (const int tri : render.triangle)
      model_pixels += tri >= 0 ? 16 : 0;
  }
  const double per_frame = static_cast<double>(model_pixels) / static_cast<double>(std::max<std::size_t>(1, frames.size()));
  const int stride = std::max(1, static_cast<int>(std::round(std::sqrt(per_frame / s.projective_max_points))));
  const CameraIntrinsics Ks = strided(stride);
  const int Ws = Ks.width, Hs = Ks.height;
  for (int it = 0; it < s.projective_iterations; ++it)
  {
    const Eigen::Isometry3d T = out.T_base_camera;
    const Eigen::Matrix3d R = T.linear();
    // Pairs first, the fit about their centroid after.
    struct Pair
    {
      Eigen::Vector3d source, target, normal;
      double weight;
    };
    std::vector<Pair> pairs;
    for (std::size_t f = 0; f < frames.size(); ++f)
    {
      const auto& cloud = *frames[f].cloud;
      if (!cloud.isOrganized() || static_cast<int>(cloud.width) != W || static_cast<int>(cloud.height) != H)
        continue;
      renderDepth(scenes[f], Ks, T, true, render);
      for (int vs = 1; vs < Hs - 1; ++vs)
        for (int us = 1; us < Ws - 1; ++us)
        {
          const std::size_t k = static_cast<std::size_t>(vs) * Ws + us;
          const int tri = render.triangle[k];
          if (tri < 0)
            continue;
          const float zr = render.depth_m[k];
          // Not on the model's silhouette or a depth step: there the pairing along the ray is ambiguous.
          bool inside = true;
          for (const std::size_t n : {k - 1, k + 1, k - Ws, k + Ws})
            if (render.triangle[n] < 0 || std::abs(render.depth_m[n] - zr) > 0.02f)
              inside = false;
          if (!inside)
            continue;
          const int u = us * stride, v = vs * stride;
          const auto& p = cloud[static_cast<std::size_t>(v) * W + u];
          if (!std::isfinite(p.z) || std::abs(p.z - zr) > s.projective_gate_m)
            continue;
          const Eigen::Vector3d ray((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
          const Eigen::Vector3d n = scenes[f].normal[tri].cast<double>();
          const double cos_theta = n.dot(R * ray.normalized());
          pairs.push_back({T * p.getVector3fMap().cast<double>(), T * (ray * zr), n,
                           1.0 / residualVarianceMm2(zr, cos_theta, K.fx)});
        }
    }
    out.points = static_cast<int>(pairs.size());
    if (pairs.size() < 50)
      return out;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const auto& q : pairs)
      centre += q.source;
    centre /= static_cast<double>(pairs.size());
    PlaneFit fit(centre);
    for (const auto& q : pairs)
      fit.add(q.source, q.target, q.normal, q.weight);
    const Eigen::Isometry3d delta = fit.solve();
    out.T_base_camera = delta * T;
    out.T_base_camera.linear() = Eigen::Quaterniond(out.T_base_camera.linear()).normalized().toRotationMatrix();
    ++out.iterations;
    out.ok = true;
    if (delta.translation().norm() < 2e-5 && Eigen::AngleAxisd(delta.linear()).angle() < 2e-5)
      break;
  }
  return out;
}

}  // namespace virtual_sensor_calibration
