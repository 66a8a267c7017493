// Help choosing the robot's next pose: candidate views compared by the information they would add to the unknowns
// of the calibration (the camera pose, and the corrections asked for), rendered from the solved camera pose.
#include "pipeline.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

namespace virtual_sensor_calibration
{
namespace
{
using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;

// The unknowns of the problem: the pose about the camera centre (rotation vector, translation), then the
// corrections asked for, each with its prior's inverse variance.
struct Unknowns
{
  int n = 6;
  int depth_offset = -1, depth_scale = -1;
  std::vector<int> joint;  ///< per active joint: its index, or -1 when its offset is not asked for
  VecX prior;              ///< inverse prior variances (0 for the pose)
  std::vector<std::string> names;
};

Unknowns unknownsOf(const RobotModel& model, const RegistrationSettings& s)
{
  Unknowns u;
  std::vector<double> prior(6, 0.0);
  u.names = {"", "", "", "", "", ""};
  auto add = [&](double sigma, const std::string& name) {
    prior.push_back(1.0 / (sigma * sigma));
    u.names.push_back(name);
    return u.n++;
  };
  if (s.estimate_depth_offset)
    u.depth_offset = add(s.depth_offset_prior_m, "depth offset");
  if (s.estimate_depth_scale)
    u.depth_scale = add(s.depth_scale_prior, "depth scale");
  for (const auto& j : model.activeJointNames())
    u.joint.push_back(s.estimate_joint_offsets ? add(s.joint_offset_prior_rad, "joint " + j + " offset") : -1);
  u.prior = Eigen::Map<VecX>(prior.data(), static_cast<Eigen::Index>(prior.size()));
  return u;
}

/// The information of the views, in all and per link (each model pixel of weight 1).
struct Information
{
  MatX total;
  std::map<int, MatX> per_link;
  std::vector<Eigen::Vector3d> points;  ///< some of the robot's points seen, base frame
  explicit Information(int n) : total(MatX::Zero(n, n)) {}
};

// The information that a still view of the robot at `joints` from T_base_camera adds to the unknowns, rendered on
// every stride-th pixel. Returns the number of model pixels used.
int addViewInformation(const RobotModel& model, const JointPositions& joints, const Eigen::Isometry3d& T,
                       const CameraIntrinsics& Ks, const Unknowns& u, Information& information)
{
  const PosedRobot posed = model.forwardKinematics(joints);
  TriangleScene scene;
  scene.addRobot(model, posed);
  DepthImage image;
  renderDepth(scene, Ks, T, true, image);
  const bool any_joint = std::any_of(u.joint.begin(), u.joint.end(), [](int k) { return k >= 0; });
  const std::vector<JointAxis> axes = any_joint ? model.jointAxes(posed) : std::vector<JointAxis>{};
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d C = T.translation();
  std::map<int, MatX> per_link;
  VecX row(u.n);
  int pixels = 0;
  for (int v = 0; v < Ks.height; ++v)
    for (int x = 0; x < Ks.width; ++x)
    {
      const std::size_t k = static_cast<std::size_t>(v) * Ks.width + x;
      const int tri = image.triangle[k];
      if (tri < 0)
        continue;
      const Eigen::Vector3d ray((x - Ks.cx) / Ks.fx, (v - Ks.cy) / Ks.fy, 1.0);
      const Eigen::Vector3d p_cam = ray * image.depth_m[k];
      const Eigen::Vector3d m = T * p_cam;
      const Eigen::Vector3d n = scene.normal[static_cast<std::size_t>(tri)].cast<double>();
      row.setZero();
      row.head<3>() = (m - C).cross(n);
      row.segment<3>(3) = n;
      if (u.depth_offset >= 0)
        row(u.depth_offset) = n.dot(R * ray);
      if (u.depth_scale >= 0)
        row(u.depth_scale) = n.dot(R * p_cam);
      const int link = scene.tag[static_cast<std::size_t>(tri)];
      for (std::size_t j = 0; j < axes.size(); ++j)
      {
        const JointAxis& a = axes[j];
        if (u.joint[j] < 0 || link < 0 || !a.moves_link[static_cast<std::size_t>(link)])
          continue;
        const Eigen::Vector3d dm = a.revolute ? Eigen::Vector3d(a.axis_base.cross(m - a.origin_base)) : a.axis_base;
        row(u.joint[j]) = -n.dot(dm);
      }
      auto it = per_link.find(link);
      if (it == per_link.end())
        it = per_link.emplace(link, MatX::Zero(u.n, u.n)).first;
      it->second.selfadjointView<Eigen::Lower>().rankUpdate(row, 1.0);
      if (pixels % 16 == 0)
        information.points.push_back(m);
      ++pixels;
    }
  for (const auto& l : per_link)
  {
    const MatX full = l.second.selfadjointView<Eigen::Lower>();
    information.total += full;
    auto it = information.per_link.find(l.first);
    if (it == information.per_link.end())
      information.per_link.emplace(l.first, full);
    else
      it->second += full;
  }
  return pixels;
}

// The covariance of the unknowns from `information` scaled by 1 / kappa, with the priors (or, data_only, without
// them: each unknown's sigma as the frames alone tell it).
MatX covarianceOf(const MatX& information, double kappa, const Unknowns& u, bool data_only)
{
  MatX M = information / kappa;
  for (int k = 6; k < u.n; ++k)
    M(k, k) += data_only ? 1e-12 * (1.0 + M(k, k)) : u.prior(k);
  return Eigen::LDLT<MatX>(M).solve(MatX::Identity(u.n, u.n));
}

double cameraSigma(const MatX& cov) { return std::sqrt(std::max(0.0, cov.block<3, 3>(3, 3).trace())); }

// The RMS over `points` of the 1-sigma displacement of a point under the pose's covariance (about the camera
// centre C): a point m moves by w x (m - C) + t.
double displacementSigma(const MatX& cov, const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& C)
{
  if (points.empty())
    return 0.0;
  const Eigen::Matrix<double, 6, 6> pose = cov.topLeftCorner<6, 6>();
  double sum = 0.0;
  for (const auto& m : points)
  {
    Eigen::Matrix<double, 3, 6> J;
    const Eigen::Vector3d d = m - C;
    J.leftCols<3>() << 0.0, d.z(), -d.y(), -d.z(), 0.0, d.x(), d.y(), -d.x(), 0.0;  // w x d = -[d]x w
    J.rightCols<3>().setIdentity();
    sum += (J * pose * J.transpose()).trace();
  }
  return std::sqrt(sum / static_cast<double>(points.size()));
}

// Each unknown's variance as the frames alone tell it, as the refinement's gate sees it: for a depth offset or
// scale, also with each link left out in turn (the larger), since the links' sizes tell them apart from the
// camera's motion and a link's mesh error changes its size.
VecX dataVariances(const Information& info, double kappa, const Unknowns& u)
{
  VecX var = covarianceOf(info.total, kappa, u, true).diagonal();
  for (const auto& l : info.per_link)
  {
    const VecX without = covarianceOf(info.total - l.second, kappa, u, true).diagonal();
    for (const int k : {u.depth_offset, u.depth_scale})
      if (k >= 0)
        var(k) = std::max(var(k), std::isfinite(without(k)) ? without(k) : std::numeric_limits<double>::infinity());
  }
  return var;
}

// As the refinement gates an unknown: its data-only variance against its prior's.
bool observable(double data_variance, double prior_weight)
{
  return data_variance * prior_weight < kObservedVarianceRatio;
}

std::string changeText(const RobotModel& model, const std::string& joint, double delta, std::size_t frame)
{
  double lo = 0.0, hi = 0.0;
  const bool prismatic = !model.jointOrigin(joint).revolute;
  (void)model.jointLimits(joint, lo, hi);
  char buf[160];
  std::snprintf(buf, sizeof(buf), "%s %+.1f %s from the pose of frame %zu", joint.c_str(),
                prismatic ? delta * 1e3 : delta * kRadToDeg, prismatic ? "mm" : "deg", frame);
  return buf;
}
}  // namespace

PoseSuggestion suggestNextPose(const RobotModel& model, const std::vector<CalibrationFrame>& frames,
                               const CameraIntrinsics& K, const RegistrationSettings& s, CalibrationResult& result,
                               double step_rad, const std::vector<std::string>& movable_joints)
{
  PoseSuggestion out;
  if (!result.uncertainty.valid || frames.empty() || result.uncertainty.translation_m <= 0.0)
    return out;
  const Unknowns u = unknownsOf(model, s);
  const std::vector<std::string>& names = model.activeJointNames();
  const Eigen::Isometry3d& T = result.T_base_camera;
  // The frames' own poses, with the joint offsets estimated.
  std::vector<JointPositions> poses;
  for (const auto& f : frames)
  {
    JointPositions q = f.joints;
    for (const auto& e : result.corrections.joints)
      if (e.estimated)
        q[e.joint] += e.offset_rad;
    poses.push_back(q);
  }
  // One stride for every view: about 2000 model pixels a view (the information is scaled to the result's anyway).
  DepthImage coarse;
  {
    TriangleScene scene;
    scene.addRobot(model, model.forwardKinematics(poses.front()));
    renderDepth(scene, K.strided(4), T, true, coarse);
  }
  int coarse_pixels = 0;
  for (const int tri : coarse.triangle)
    coarse_pixels += tri >= 0 ? 16 : 0;
  const int stride = std::max(1, static_cast<int>(std::round(std::sqrt(coarse_pixels / 2000.0))));
  const CameraIntrinsics Ks = K.strided(stride);

  Information now(u.n);
  std::vector<int> frame_pixels;
  for (const auto& q : poses)
    frame_pixels.push_back(addViewInformation(model, q, T, Ks, u, now));
  // The scale of the information that makes the frames alone predict the result's own uncertainty at the camera
  // centre (the noise, and the model error that the pixels' count does not show); the priors do not scale, so it
  // is found by a few fixed-point steps from the pose's alone.
  const MatX pose_cov = Eigen::LDLT<MatX>(MatX(now.total.topLeftCorner<6, 6>())).solve(MatX::Identity(6, 6));
  const double pixel_var = pose_cov.block<3, 3>(3, 3).trace();
  if (!(pixel_var > 0.0) || !std::isfinite(pixel_var))
    return out;
  const double target = result.uncertainty.translation_m;
  double kappa = target * target / pixel_var;
  for (int i = 0; i < 6; ++i)
  {
    const double predicted = cameraSigma(covarianceOf(now.total, kappa, u, false));
    if (!(predicted > 0.0) || std::abs(predicted / target - 1.0) < 0.01)
      break;
    kappa *= (target / predicted) * (target / predicted);
  }
  const MatX cov_now = covarianceOf(now.total, kappa, u, false);
  out.camera_sigma_m = cameraSigma(cov_now);
  out.displacement_m = displacementSigma(cov_now, now.points, T.translation());
  const VecX data_now = dataVariances(now, kappa, u);

  double best_score = std::numeric_limits<double>::infinity();
  VecX best_data;
  // Per joint offset held at 0: the candidate that tells it best, and its data-only variance then.
  std::vector<double> best_joint_var(names.size(), std::numeric_limits<double>::infinity());
  std::vector<std::string> best_joint_change(names.size());
  for (std::size_t f = 0; f < poses.size(); ++f)
    for (const auto& joint : names)
      for (const double sign : {1.0, -1.0})
      {
        if (!movable_joints.empty() &&
            std::find(movable_joints.begin(), movable_joints.end(), joint) == movable_joints.end())
          continue;
        JointPositions q = poses[f];
        double lo = 0.0, hi = 0.0;
        double target = q[joint] + sign * step_rad;
        if (model.jointLimits(joint, lo, hi))
          target = std::min(hi, std::max(lo, target));
        const double delta = target - q[joint];
        if (std::abs(delta) < 0.5 * step_rad)
          continue;  // at its limit that way
        q[joint] = target;
        Information with = now;
        const int pixels = addViewInformation(model, q, T, Ks, u, with);
        if (pixels < frame_pixels[f] / 2)
          continue;  // the robot would leave the view, or turn its thin side to it
        const MatX cov = covarianceOf(with.total, kappa, u, false);
        // The smallest displacement at the robot that the camera's uncertainty means (over the frames' robot points):
        // the figure a user sees; the corrections are nuisances here, their own needs go to the hints below.
        const double score = displacementSigma(cov, now.points, T.translation());
        const VecX data = dataVariances(with, kappa, u);
        if (score < best_score)
        {
          best_score = score;
          best_data = data;
          out.valid = true;
          out.joints = frames[f].joints;  // as the robot reports them, to command it there
          out.joints[joint] += delta;
          out.change = changeText(model, joint, delta, f);
          out.camera_sigma_after_m = cameraSigma(cov);
          out.displacement_after_m = score;
        }
        for (std::size_t j = 0; j < names.size(); ++j)
        {
          const int k = u.joint[j];
          if (k >= 0 && data(k) < best_joint_var[j])
          {
            best_joint_var[j] = data(k);
            best_joint_change[j] = changeText(model, joint, delta, f);
          }
        }
      }
  if (!out.valid)
    return out;
  for (int k = 6; k < u.n; ++k)
    if (!observable(data_now(k), u.prior(k)) && observable(best_data(k), u.prior(k)))
      out.newly_observable.push_back(u.names[static_cast<std::size_t>(k)]);
  char buf[200];
  for (auto& e : result.corrections.joints)
  {
    const auto it = std::find(names.begin(), names.end(), e.joint);
    const std::size_t j = static_cast<std::size_t>(it - names.begin());
    if (e.estimated || e.observable || it == names.end() || u.joint[j] < 0)
      continue;  // estimated, or told and found to be 0
    const double sigma = std::sqrt(best_joint_var[j]);
    if (!std::isfinite(sigma) || best_joint_change[j].empty() || sigma * sigma * u.prior(u.joint[j]) > 1e4)
      std::snprintf(buf, sizeof(buf), "no single move of one joint by %.0f deg tells it apart from the camera's motion",
                    step_rad * kRadToDeg);
    else if (observable(best_joint_var[j], u.prior(u.joint[j])))
      std::snprintf(buf, sizeof(buf), "a view at %s would make it observable (to %.3f deg)",
                    best_joint_change[j].c_str(), sigma * kRadToDeg);
    else
      std::snprintf(buf, sizeof(buf),
                    "no single move of one joint by %.0f deg makes it observable (best: %s, to %.3f deg)",
                    step_rad * kRadToDeg, best_joint_change[j].c_str(), sigma * kRadToDeg);
    e.observability_hint = buf;
  }
  return out;
}

}  // namespace virtual_sensor_calibration
