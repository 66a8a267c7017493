// The last refinement: every real pixel of the robot is paired with the rendered model along its own ray
// (projective association), so the sensor's axial noise never changes which model point a pixel is paired with,
// and a real pixel outside the model's image (clutter beside the robot) is never paired at all. The fit is
// iteratively reweighted: a Tukey biweight on the point-to-plane residual, with its scale taken from the
// residuals themselves (the median absolute residual), so clutter touching the robot, parts the model lacks and
// mixed pixels count for little or nothing, whatever the sensor. Real pixels at depth discontinuities and the
// model's own silhouette and depth steps are left out.
#include "pipeline.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>

namespace virtual_sensor_calibration
{
namespace
{
constexpr double kTukeyC = 4.685;  // 95 % efficiency for Gaussian residuals
constexpr double kMadToSigma = 1.4826;
struct Pair
{
  Eigen::Vector3d source, target, normal;
  double residual;
  long group;  ///< frame and link
  double depth_m, incidence;  ///< along the ray; |cos| of the angle between the ray and the normal
  double scale_m;  ///< the robust scale of pairs like this one
};

// The scale of the residuals is taken from the residuals themselves, per class of pair: the noise of every depth
// sensor grows with the depth and changes with the incidence, by laws that differ from sensor to sensor. The
// pairs are binned by incidence (three bins) and by depth (terciles); a bin with too few pairs takes the overall
// scale. Returns the overall scale.
double assignScales(std::vector<Pair>& pairs, double floor_m)
{
  std::vector<double> all(pairs.size()), depths(pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i)
    all[i] = pairs[i].residual, depths[i] = pairs[i].depth_m;
  const double overall = robustScale(all, floor_m);
  std::sort(depths.begin(), depths.end());
  const double z1 = depths[depths.size() / 3], z2 = depths[2 * depths.size() / 3];
  auto bin = [&](const Pair& q) {
    const int b_inc = q.incidence > 0.7 ? 0 : q.incidence > 0.4 ? 1 : 2;
    const int b_z = q.depth_m < z1 ? 0 : q.depth_m < z2 ? 1 : 2;
    return 3 * b_inc + b_z;
  };
  std::vector<std::vector<double>> binned(9);
  for (const auto& q : pairs)
    binned[bin(q)].push_back(q.residual);
  std::array<double, 9> scale;
  for (int b = 0; b < 9; ++b)
    scale[b] = binned[b].size() >= 100 ? robustScale(binned[b], floor_m) : overall;
  for (auto& q : pairs)
    q.scale_m = scale[bin(q)];
  return overall;
}

// Tukey's biweight at the pair's own scale, times its inverse variance relative to the overall scale.
double pairWeight(const Pair& q, double overall_scale_m)
{
  const double ratio = overall_scale_m / q.scale_m;
  return tukeyWeight(q.residual, q.scale_m) * ratio * ratio;
}
}  // namespace

bool atDepthEdge(const pcl::PointCloud<pcl::PointXYZ>& organized, int u, int v, int radius_px, double jump_fraction)
{
  if (radius_px <= 0)
    return false;
  const int W = static_cast<int>(organized.width), H = static_cast<int>(organized.height);
  const float z = organized[static_cast<std::size_t>(v) * W + u].z;
  const float jump = static_cast<float>(jump_fraction) * z;
  for (int dv = -radius_px; dv <= radius_px; ++dv)
    for (int du = -radius_px; du <= radius_px; ++du)
    {
      const int uu = u + du, vv = v + dv;
      if (uu < 0 || vv < 0 || uu >= W || vv >= H)
        return true;
      const float zn = organized[static_cast<std::size_t>(vv) * W + uu].z;
      if (std::abs(zn - z) > jump)  // false for a missing neighbour: a dropout alone is no edge
        return true;
    }
  return false;
}

double robustScale(std::vector<double> residuals, double floor)
{
  if (residuals.empty())
    return floor;
  for (double& r : residuals)
    r = std::abs(r);
  const auto mid = residuals.begin() + static_cast<std::ptrdiff_t>(residuals.size() / 2);
  std::nth_element(residuals.begin(), mid, residuals.end());
  return std::max(floor, kMadToSigma * *mid);
}

double tukeyWeight(double residual, double scale)
{
  const double x = residual / (kTukeyC * scale);
  return std::abs(x) < 1.0 ? (1.0 - x * x) * (1.0 - x * x) : 0.0;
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
                                   const Eigen::Isometry3d& T_init, const RegistrationSettings& s,
                                   const PreprocessSettings& pre)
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
  // The model's silhouette and depth steps, dilated: pairing along the ray is ambiguous there.
  const int border = std::max(1, (pre.edge_radius_px + stride - 1) / stride);
  std::vector<Pair> pairs;
  double scale_m = 0.0;
  for (int it = 0; it < s.projective_iterations; ++it)
  {
    const Eigen::Isometry3d T = out.T_base_camera;
    pairs.clear();
    for (std::size_t f = 0; f < frames.size(); ++f)
    {
      const auto& cloud = *frames[f].cloud;
      if (!cloud.isOrganized() || static_cast<int>(cloud.width) != W || static_cast<int>(cloud.height) != H)
        continue;
      renderDepth(scenes[f], Ks, T, true, render);
      for (int vs = border; vs < Hs - border; ++vs)
        for (int us = border; us < Ws - border; ++us)
        {
          const std::size_t k = static_cast<std::size_t>(vs) * Ws + us;
          const int tri = render.triangle[k];
          if (tri < 0)
            continue;
          const float zr = render.depth_m[k];
          bool inside = true;
          for (int dv = -border; dv <= border && inside; ++dv)
            for (int du = -border; du <= border && inside; ++du)
            {
              const std::size_t n = k + static_cast<std::ptrdiff_t>(dv) * Ws + du;
              if (render.triangle[n] < 0 || std::abs(render.depth_m[n] - zr) > 0.02f + 0.02f * zr)
                inside = false;
            }
          if (!inside)
            continue;
          const int u = us * stride, v = vs * stride;
          const auto& p = cloud[static_cast<std::size_t>(v) * W + u];
          if (!std::isfinite(p.z) || std::abs(p.z - zr) > s.projective_gate_m ||
              atDepthEdge(cloud, u, v, pre.edge_radius_px, pre.edge_jump_fraction))
            continue;
          const Eigen::Vector3d ray((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
          const Eigen::Vector3d n = scenes[f].normal[tri].cast<double>();
          const Eigen::Vector3d source = T * p.getVector3fMap().cast<double>(), target = T * (ray * zr);
          const double incidence = std::abs(n.dot(T.linear() * ray.normalized()));
          pairs.push_back({source, target, n, n.dot(source - target), static_cast<long>(f) * 100000 + scenes[f].tag[tri],
                           zr, incidence, 0.0});
        }
    }
    out.points = static_cast<int>(pairs.size());
    if (pairs.size() < 50)
      return out;
    scale_m = assignScales(pairs, s.robust_scale_floor_m);
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const auto& q : pairs)
      centre += q.source;
    centre /= static_cast<double>(pairs.size());
    PlaneFit fit(centre);
    for (const auto& q : pairs)
    {
      const double w = pairWeight(q, scale_m);
      if (w > 0.0)
        fit.add(q.source, q.target, q.normal, w);
    }
    const Eigen::Isometry3d delta = fit.solve();
    out.T_base_camera = delta * T;
    out.T_base_camera.linear() = Eigen::Quaterniond(out.T_base_camera.linear()).normalized().toRotationMatrix();
    ++out.iterations;
    out.ok = true;
    if (delta.translation().norm() < 2e-5 && Eigen::AngleAxisd(delta.linear()).angle() < 2e-5)
      break;
  }
  // The uncertainty of the result, from the last association, for a small motion x = (rotation vector, translation)
  // about the robot's centre: the larger of two estimates.
  // - The sandwich A^-1 B A^-1 of the reweighted least squares (A = sum w J J^T, B = sum w^2 r^2 J J^T): the
  //   pixels' own scatter, as if independent.
  // - A delete-one-group jackknife, the groups being the links of each frame: model error (a link's mesh, its
  //   joint's encoder) moves a whole link's pixels together, which no per-pixel figure sees.
  out.centre_base = Eigen::Vector3d::Zero();
  for (const auto& q : pairs)
    out.centre_base += q.target;
  out.centre_base /= static_cast<double>(std::max<std::size_t>(1, pairs.size()));
  using Mat6 = Eigen::Matrix<double, 6, 6>;
  using Vec6 = Eigen::Matrix<double, 6, 1>;
  Mat6 A = Mat6::Zero(), B = Mat6::Zero();
  Vec6 b = Vec6::Zero();
  std::map<long, std::pair<Mat6, Vec6>> groups;
  out.robot_points_base.clear();
  for (const auto& q : pairs)
  {
    const double w = pairWeight(q, scale_m);
    if (!(w > 0.0))
      continue;
    Vec6 J;
    J.head<3>() = (q.target - out.centre_base).cross(q.normal);
    J.tail<3>() = q.normal;
    const Mat6 JJ = J * J.transpose();
    A.noalias() += w * JJ;
    B.noalias() += w * w * q.residual * q.residual * JJ;
    b.noalias() -= w * q.residual * J;
    auto& g = groups.emplace(q.group, std::make_pair(Mat6::Zero(), Vec6::Zero())).first->second;
    g.first.noalias() += w * JJ;
    g.second.noalias() -= w * q.residual * J;
    out.robot_points_base.push_back(q.target);
  }
  out.inliers = static_cast<int>(out.robot_points_base.size());
  out.residual_scale_m = scale_m;
  out.covariance.setZero();
  const Eigen::LDLT<Mat6> ldlt(A);
  if (out.inliers >= 50 && ldlt.info() == Eigen::Success)
  {
    const Mat6 A_inv = ldlt.solve(Mat6::Identity());
    Mat6 sandwich = A_inv * B * A_inv;
    Mat6 jackknife = Mat6::Zero();
    const double G = static_cast<double>(groups.size());
    if (groups.size() >= 3)
    {
      std::vector<Vec6> x;
      Vec6 mean = Vec6::Zero();
      for (const auto& g : groups)
      {
        const Eigen::LDLT<Mat6> part(A - g.second.first);
        if (part.info() != Eigen::Success)
          continue;
        x.push_back(part.solve(b - g.second.second));
        if (!x.back().allFinite())
          x.pop_back();
        else
          mean += x.back();
      }
      if (x.size() >= 3)
      {
        mean /= static_cast<double>(x.size());
        for (const auto& xi : x)
          jackknife.noalias() += (xi - mean) * (xi - mean).transpose();
        jackknife *= (G - 1.0) / G;
      }
    }
    // Elementwise larger, per direction: compare the traces of the rotation and the translation blocks.
    out.covariance = jackknife.trace() > sandwich.trace() ? jackknife : sandwich;
    out.covariance_valid = out.covariance.allFinite();
  }
  out.stride_px = stride;
  return out;
}

}  // namespace virtual_sensor_calibration
