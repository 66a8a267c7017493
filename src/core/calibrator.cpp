#include "virtual_sensor_calibration/core/calibrator.h"

#include "pipeline.h"

#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/frame_io.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

namespace virtual_sensor_calibration
{
namespace
{
using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point start)
{
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

struct Solution
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  FitStatistics fit;
  FitStatistics initial_fit;
  RegTree::Ptr tree;
  DepthAgreement agreement;
  int iterations = 0;
  int rescans = 0;
  double fitness = 0.0;
  int cropped_points = 0;
  bool ok = false;
  /// The last refinement was asked for, the clouds are images it can use, yet it did not refine: too few of the
  /// robot's pixels meet the model, or its step left its own gate. The pose is then not where the robot is.
  bool refinement_failed = false;
  RegCloud::Ptr source{new RegCloud};
  RegCloud::Ptr target{new RegCloud};
  PoseUncertainty uncertainty;
  ModelCorrections corrections;

  /// Ranks solutions of one problem: more inliers, then a lower cost.
  double score() const { return fit.inliers - 1000.0 * fit.truncated_cost; }
};

// The refinement's covariance of a small motion about its centre, as the user reads it: at the camera centre, in
// orientation, and as the displacement of the robot's own points.
PoseUncertainty uncertaintyAt(const ProjectiveOutcome& refined, const Eigen::Isometry3d& T_base_camera)
{
  PoseUncertainty u;
  if (!refined.covariance_valid || refined.robot_points_base.empty())
    return u;
  u.valid = true;
  u.covariance = refined.covariance;
  const Eigen::Matrix3d rot = refined.covariance.topLeftCorner<3, 3>();
  u.rotation_rad = std::sqrt(std::max(0.0, rot.trace()));
  // A point q moves by w x (q - c) + t = [-(q - c)x, I] x.
  auto pointVariance = [&](const Eigen::Vector3d& q) {
    Eigen::Matrix<double, 3, 6> J;
    const Eigen::Vector3d d = q - refined.centre_base;
    J.leftCols<3>() << 0, d.z(), -d.y(), -d.z(), 0, d.x(), d.y(), -d.x(), 0;
    J.rightCols<3>().setIdentity();
    return std::max(0.0, (J * refined.covariance * J.transpose()).trace());
  };
  u.translation_m = std::sqrt(pointVariance(T_base_camera.translation()));
  double sum = 0.0;
  for (const auto& q : refined.robot_points_base)
    sum += pointVariance(q);
  u.displacement_m = std::sqrt(sum / static_cast<double>(refined.robot_points_base.size()));
  return u;
}

// The frames with screened clouds (frame_io.h): what no search can take is NaN. A frame without a usable
// point, or with a cloud in other units than metres, is an input error; left-out points are a warning of the result.
std::vector<CalibrationFrame> screenFrames(const std::vector<CalibrationFrame>& frames,
                                           std::vector<std::string>& warnings, int threads)
{
  std::vector<CalibrationFrame> screened = frames;
  for (std::size_t f = 0; f < screened.size(); ++f)
  {
    const std::string name = "frame " + std::to_string(f);
    if (!screened[f].cloud || screened[f].cloud->empty())
      throw InputError(name + ": the cloud is empty");
    const ScreenedCloud s = screenCloud(screened[f].cloud, threads);
    if (s.usable == 0)
      throw InputError(name + ": the cloud has no usable point (every point is " + unusablePointsText() + ")");
    if (s.replaced > 0)
      warnings.push_back(name + ": " + replacedPointsText(s.replaced) + " were left out");
    checkMetricUnits(*s.cloud, name);
    screened[f].cloud = s.cloud;
  }
  return screened;
}

// Checks every frame (a cloud, of the intrinsics' size) and poses the model for it; throws InputError naming the
// frame.
void poseFrames(const RobotModel& model, const CameraIntrinsics& K, const std::vector<CalibrationFrame>& frames,
                std::vector<PosedRobot>& posed)
{
  posed.resize(frames.size());
  for (std::size_t f = 0; f < frames.size(); ++f)
  {
    checkIntrinsicsMatchCloud(K, *frames[f].cloud, "frame " + std::to_string(f));
    for (const auto& v : frames[f].joint_velocities)
      if (!std::isfinite(v.second))
        throw InputError("frame " + std::to_string(f) + ": the velocity of joint '" + v.first + "' is not finite");
    try
    {
      model.forwardKinematics(frames[f].joints, posed[f]);
    }
    catch (const InputError& e)
    {
      throw InputError("frame " + std::to_string(f) + ": " + e.what());
    }
  }
}

// The frames as the estimated corrections say they are: each cloud's depths corrected (z' = s z + b along the
// pixel's ray) and the robot posed at the corrected joints (joint offsets, and velocity times the time offset).
// False, with nothing written, when the corrections change nothing.
bool applyCorrections(const RobotModel& model, const ModelCorrections& c, const std::vector<CalibrationFrame>& frames,
                      std::vector<CalibrationFrame>& corrected, std::vector<PosedRobot>& posed)
{
  const bool depth = c.depth_offset_m != 0.0 || c.depth_scale != 1.0;
  const double dt = c.time_offset_observed ? c.time_offset_s : 0.0;
  bool joints = dt != 0.0;
  for (const auto& e : c.joints)
    joints = joints || (e.estimated && e.offset_rad != 0.0);
  if (!depth && !joints)
    return false;
  corrected = frames;
  posed.resize(frames.size());
  for (std::size_t f = 0; f < frames.size(); ++f)
  {
    if (depth)
    {
      pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>(*frames[f].cloud));
      for (auto& p : *cloud)
        if (std::isfinite(p.z) && p.z > 0.0f)
          p.getVector3fMap() *= static_cast<float>(c.depth_scale + c.depth_offset_m / p.z);
      corrected[f].cloud = cloud;
    }
    JointPositions& q = corrected[f].joints;
    for (const auto& e : c.joints)
      if (e.estimated)
        q[e.joint] += e.offset_rad;
    for (const auto& v : frames[f].joint_velocities)
      if (q.count(v.first))
        q[v.first] += v.second * dt;
    model.forwardKinematics(q, posed[f]);
  }
  return true;
}

// The last refinement can use every frame: each cloud is an image of the camera.
bool refinable(const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& K)
{
  return std::all_of(frames.begin(), frames.end(), [&](const CalibrationFrame& f) { return isImageOf(*f.cloud, K); });
}

std::string fmt(const char* format, double a, double b = 0.0)
{
  char buf[160];
  std::snprintf(buf, sizeof(buf), format, a, b);
  return buf;
}
}  // namespace

struct Calibrator::Impl
{
  Impl(const RobotModel& model, const CameraIntrinsics& intrinsics, const CalibrationSettings& s)
    : intrinsics(intrinsics)
  {
    // One sensor a thread, for the frames of a solve; the first renders on all the threads when it is alone. A
    // sensor takes its memory at its first scan.
    const int threads = threadCount(s.registration.threads);
    sensors.reserve(static_cast<std::size_t>(threads));
    for (int t = 0; t < threads; ++t)
      sensors.emplace_back(model, intrinsics, s.virtual_sensor, t == 0 ? threads : 1);
    scans.resize(sensors.size());
  }
  std::vector<VirtualSensor> sensors;
  std::vector<VirtualScan> scans;
  CameraIntrinsics intrinsics;
  std::vector<PosedRobot> posed;
};

Calibrator::Calibrator(std::shared_ptr<const RobotModel> model, const CalibrationSettings& settings,
                       const CameraIntrinsics& intrinsics)
  : model_(std::move(model)), settings_(settings)
{
  if (!model_)
    throw std::invalid_argument("Calibrator: no robot model");
  if (model_->geometry().empty())
    throw InputError("robot model '" + model_->name() + "' has no geometry to register against");
  impl_.reset(new Impl(*model_, intrinsics, settings));
}

Calibrator::~Calibrator() = default;

void Calibrator::setIntrinsics(const CameraIntrinsics& intrinsics)
{
  checkIntrinsics(intrinsics, "Calibrator::setIntrinsics");
  impl_.reset(new Impl(*model_, intrinsics, settings_));
}

const CameraIntrinsics& Calibrator::intrinsics() const { return impl_->intrinsics; }

namespace
{
// A good solution whose rendered robot agrees with this much of the real depth image has found the robot: the
// search stops there, however noisy the sensor's depths (its residual then says little).
constexpr double kSettledDepthMatch = 0.8;
// Two solutions this close end in the same basin.
constexpr double kSameEndM = 0.01;
constexpr double kSameEndRad = 1.0 * kDegToRad;
// A solution this far from the guess, twice the 25 cm / 25 deg that the start search is made for, more likely fits
// something else of the robot's shape (a second robot of the same kind in view) than the robot: it does not end the
// search, and a good solution nearer the guess wins over it. Where none is found, it stands.
constexpr double kNearGuessM = 0.5;
constexpr double kNearGuessRad = 50.0 * kDegToRad;
bool nearGuess(const Eigen::Isometry3d& T, const Eigen::Isometry3d& T_guess)
{
  const Eigen::Isometry3d d = T_guess.inverse() * T;
  return d.translation().norm() <= kNearGuessM && Eigen::AngleAxisd(d.linear()).angle() <= kNearGuessRad;
}

// One registration problem solved from one start pose: re-scan, crop, ICP, until the pose stops moving. An empty
// `first_schedule` runs no ICP: the last refinement alone moves the pose.
Solution solveFrom(const RobotModel& model, std::vector<VirtualSensor>& sensors, std::vector<VirtualScan>& scans,
                   const std::vector<PosedRobot>& posed,
                   const std::vector<CalibrationFrame>& frames, const CalibrationSettings& s,
                   const CameraIntrinsics& K, const Eigen::Isometry3d& T_start, double first_margin_m,
                   const std::vector<double>& first_schedule, int max_rescans, bool evaluate_start,
                   StageTimings& ms, CalibrationDebug* debug)
{
  Solution sol;
  sol.T = T_start;
  const auto& r = s.registration;
  const int threads = threadCount(r.threads);
  // A solve without ICP (a tracking update) refines from its start at once, on another thread, beside the crop
  // and the fit at the start.
  Beside<ProjectiveOutcome> early_refinement;
  if (first_schedule.empty() && r.projective_refinement && threads > 1 && refinable(frames, K))
    early_refinement = runBeside([&] {
      return refineProjective(model, posed, frames, K, T_start, r, s.preprocess);
    });
  const double gate_m = std::max(s.quality.inlier_distance_m, 2.0 * s.preprocess.voxel_leaf_m);
  RegTree::Ptr tree;
  Eigen::Isometry3d T_cropped = T_start;
  // The cropped real points, the virtual scan at sol.T and the search over it, of the given frames and poses of
  // the robot. One frame's virtual side runs beside its crop when a thread is free (several frames: their crops
  // take the threads, and then their virtual sides; a tracking update: its early refinement takes one).
  auto prepare = [&](const std::vector<CalibrationFrame>& fs, const std::vector<PosedRobot>& ps, bool recrop,
                     double margin) {
    StageTimings side;  // the virtual side's
    auto virtualSide = [&] {
      sol.target->clear();
      // Each frame scanned and preprocessed by a sensor of its thread, put together in the frames' order.
      const std::size_t lanes = std::min(sensors.size(), fs.size());
      std::vector<RegCloud> parts(fs.size());
      std::vector<double> scan_ms(fs.size(), 0.0), preprocess_ms(fs.size(), 0.0);
      const auto t_side = Clock::now();
      parallelFor(lanes, static_cast<int>(lanes), [&](std::size_t lane) {
        for (std::size_t f = lane; f < fs.size(); f += lanes)
        {
          auto t0 = Clock::now();
          sensors[lane].scan(ps[f], sol.T, scans[lane]);
          scan_ms[f] = msSince(t0);
          t0 = Clock::now();
          preprocessVirtual(scans[lane], s.preprocess, ps[f].bounds_base, margin, sol.T.translation(),
                            static_cast<float>(f), parts[f]);
          if (debug && f == 0)
            debug->virtual_cloud_base = scans[lane].points;
          preprocess_ms[f] = msSince(t0);
        }
      });
      for (const auto& p : parts)
        *sol.target += p;
      // On several threads the stages share the time the side took as they shared the work.
      const double scanning = std::accumulate(scan_ms.begin(), scan_ms.end(), 0.0);
      const double busy = scanning + std::accumulate(preprocess_ms.begin(), preprocess_ms.end(), 0.0);
      const double wall = msSince(t_side);
      const double scan_share = busy > 0.0 ? scanning / busy : 0.0;
      side.virtual_scan += (lanes > 1 ? wall : busy) * scan_share;
      side.preprocess += (lanes > 1 ? wall : busy) * (1.0 - scan_share);
      const auto t0 = Clock::now();
      tree = sol.target->size() >= 10 ? makeLabelledTree(sol.target, r.search_epsilon, r.grid_search) : nullptr;
      side.registration += msSince(t0);
    };
    Beside<void> beside;
    if (recrop && threads > 1 && fs.size() == 1 && !early_refinement.valid())
      beside = runBeside(virtualSide);
    if (recrop)
    {
      const auto t0 = Clock::now();
      sol.source->clear();
      sol.cropped_points = 0;
      T_cropped = sol.T;
      // The frames' crops on the threads asked for, put together in the frames' order.
      std::vector<RegCloud> parts(fs.size());
      std::vector<int> counts(fs.size(), 0);
      parallelFor(fs.size(), threads, [&](std::size_t f) {
        counts[f] = preprocessReal(fs[f].cloud, s.preprocess, K, ps[f].bounds_base, margin, sol.T,
                                   static_cast<float>(f), parts[f], debug && f == 0 ? &debug->cropped_camera : nullptr);
      });
      for (std::size_t f = 0; f < fs.size(); ++f)
      {
        sol.cropped_points += counts[f];
        *sol.source += parts[f];
      }
      ms.preprocess += msSince(t0);
    }
    if (beside.valid())
      beside.get();
    else
      virtualSide();
    ms.virtual_scan += side.virtual_scan;
    ms.preprocess += side.preprocess;
    ms.registration += side.registration;
  };
  // Where the last refinement follows, the ICP only has to bring the pose into its reach, and the refinement uses
  // every pixel of every frame: the ICP of k frames takes every k-th of their real points (the frames' points are
  // put together frame by frame, so each frame gives its share), about as many as one frame gives. The checks use
  // them all.
  const bool refinement_follows = r.projective_refinement && refinable(frames, K);
  const std::size_t icp_stride = refinement_follows ? frames.size() : 1;
  RegCloud::Ptr icp_source = sol.source;
  double last_moved_m = std::numeric_limits<double>::infinity();  // the last re-scan's step at the robot
  for (int pass = 0; pass <= max_rescans; ++pass)
  {
    // The real cloud is cropped again only when the estimate has moved enough to change what the crop keeps.
    const Eigen::Isometry3d moved = T_cropped.inverse() * sol.T;
    const bool recrop = pass == 0 || pass == 1 || moved.translation().norm() > 0.01 ||
                        Eigen::AngleAxisd(moved.linear()).angle() > 0.01;
    prepare(frames, posed, recrop, pass == 0 ? first_margin_m : s.preprocess.crop_margin_m);
    if (recrop && icp_stride > 1)
    {
      icp_source.reset(new RegCloud);
      for (std::size_t i = 0; i < sol.source->size(); i += icp_stride)
        icp_source->push_back((*sol.source)[i]);
    }
    auto t0 = Clock::now();
    if (sol.target->size() < 10 || sol.source->size() < 10)
    {
      ms.registration += msSince(t0);
      return sol;
    }
    if (pass == 0 && evaluate_start)
      sol.initial_fit = evaluateFit(*sol.source, sol.target, tree, sol.T, s.quality, gate_m, false);
    if (first_schedule.empty())
    {
      ms.registration += msSince(t0);
      break;
    }
    const std::vector<double> fine{r.correspondence_schedule_m.back()};
    const AlignOutcome out = alignIcp(icp_source, sol.target, tree, sol.T, r, pass == 0 ? first_schedule : fine);
    ms.registration += msSince(t0);
    if (!out.ok)
      return sol;
    sol.iterations += out.iterations;
    sol.fitness = out.fitness;
    const Eigen::Isometry3d T_before = sol.T;
    const Eigen::Isometry3d delta = T_before.inverse() * out.T_base_camera;
    sol.T = out.T_base_camera;
    sol.rescans = pass;
    if (delta.translation().norm() < r.rescan_translation_tolerance_m &&
        Eigen::AngleAxisd(delta.linear()).angle() < r.rescan_rotation_tolerance_rad)
      break;
    // Re-scans whose steps at the robot (the RMS motion of the real points), already within the last stage's
    // correspondence distance, no longer shrink do not converge: frames that disagree (the model's error differs
    // from view to view) pull the correspondences back and forth. The last refinement, which weighs every pixel
    // robustly, takes the pose on from there. (A longer step is still on its way.) Several frames stop at the
    // first such step: their ICP sees every k-th real point, and the refinement every pixel of every frame.
    if (refinement_follows && pass >= 1)
    {
      double moved_sq = 0.0;
      for (const auto& q : *icp_source)
      {
        const Eigen::Vector3d p(q.x, q.y, q.z);
        moved_sq += (sol.T * p - T_before * p).squaredNorm();
      }
      const double moved_m = std::sqrt(moved_sq / static_cast<double>(icp_source->size()));
      if (moved_m < fine.front() && (moved_m >= last_moved_m || frames.size() > 1))
        break;
      last_moved_m = moved_m;
    }
  }
  auto t0 = Clock::now();
  const std::vector<CalibrationFrame>* checked_frames = &frames;
  const std::vector<PosedRobot>* checked_posed = &posed;
  std::vector<CalibrationFrame> corrected_frames;
  std::vector<PosedRobot> corrected_posed;
  if (r.projective_refinement)
  {
    // On clouds it can use, a refinement that does not refine means the pose is off (cleared below when it does).
    sol.refinement_failed = refinement_follows;
    const ProjectiveOutcome refined = early_refinement.valid()
                                          ? early_refinement.get()
                                          : refineProjective(model, posed, frames, K, sol.T, r, s.preprocess);
    // Trusted only as a refinement: a step that moves the robot's points by more than the refinement's own gate
    // (the median point) is not one.
    const Eigen::Isometry3d step = refined.T_base_camera * sol.T.inverse();  // base frame motion
    std::vector<double> moved_m;
    for (const auto& q : refined.robot_points_base)
      moved_m.push_back((step * q - q).norm());
    if (refined.ok && !moved_m.empty() && upperMedian(std::move(moved_m)) < r.projective_gate_m)
    {
      sol.T = refined.T_base_camera;
      sol.iterations += refined.iterations;
      sol.uncertainty = uncertaintyAt(refined, sol.T);
      sol.corrections = refined.corrections;
      sol.refinement_failed = false;
      // The checks of the result see the corrected sensor and robot: what was estimated is applied to the clouds
      // and the robot's poses, and the clouds are cropped and the model scanned again.
      if (applyCorrections(model, sol.corrections, frames, corrected_frames, corrected_posed))
      {
        ms.registration += msSince(t0);
        prepare(corrected_frames, corrected_posed, true, s.preprocess.crop_margin_m);
        t0 = Clock::now();
        if (sol.target->size() < 10 || sol.source->size() < 10)
          return sol;
        checked_frames = &corrected_frames;
        checked_posed = &corrected_posed;
      }
    }
  }
  // The depth agreement beside the fit, when there are two threads.
  auto agreement = [&] {
    return depthAgreement(model, *checked_posed, *checked_frames, K, sol.T, s.quality.depth_tolerance_m,
                          s.preprocess.min_range_m, s.preprocess.max_range_m);
  };
  Beside<DepthAgreement> agreement_beside;
  if (threads > 1)
    agreement_beside = runBeside(agreement);
  sol.fit = evaluateFit(*sol.source, sol.target, tree, sol.T, s.quality, gate_m);
  sol.tree = tree;
  sol.agreement = agreement_beside.valid() ? agreement_beside.get() : agreement();
  ms.registration += msSince(t0);
  sol.ok = true;
  return sol;
}

// The quality gate: why a solution is not to be trusted, or empty. `with_uncertainty`: also its predicted
// uncertainty, which says how well the views pin the pose down, not whether the search found the right basin (so
// it does not send the search on to other start hypotheses).
std::string gateReason(const Solution& sol, const CalibrationSettings& s, std::size_t frames, bool with_uncertainty = true)
{
  const auto& q = s.quality;
  if (!sol.ok)
    return "registration failed: too few points of the robot in view (is the camera looking at the robot, and is the "
           "initial guess within about 25 cm / 25 deg?)";
  if (sol.cropped_points < q.min_points * static_cast<int>(frames))
    return fmt("only %.0f real points near the robot (need %.0f): the camera does not see the robot where the estimate "
               "puts it",
               sol.cropped_points, q.min_points * static_cast<double>(frames));
  const double ratio = sol.fit.points > 0 ? static_cast<double>(sol.fit.inliers) / sol.fit.points : 0.0;
  if (ratio < q.min_inlier_ratio)
    return fmt("inlier ratio %.2f is below min_inlier_ratio %.2f: the real cloud does not match the robot model", ratio,
               q.min_inlier_ratio);
  if (sol.fit.rmse_m > q.max_rmse_m)
    return fmt("inlier RMSE %.2f mm is above max_rmse_m %.2f mm", sol.fit.rmse_m * 1e3, q.max_rmse_m * 1e3);
  // Coverage means something only for a visible scan; a whole-surface scan also holds the far side.
  if (s.virtual_sensor.mode == VirtualScanMode::Visible && sol.fit.coverage < q.min_virtual_coverage)
    return fmt("only %.0f %% of the visible robot surface is matched by real points: the robot is not where the "
               "estimate puts it",
               sol.fit.coverage * 100.0);
  if (sol.agreement.match_ratio < q.min_depth_match)
    return fmt("only %.0f %% of the pixels where the robot should be seen have a matching depth (need %.0f %%)",
               sol.agreement.match_ratio * 100.0, q.min_depth_match * 100.0);
  if (sol.refinement_failed)
    return "the last refinement could not refine: too few of the robot's pixels meet the model, or its step moved "
           "the robot by more than projective_gate_m (the pose is off)";
  if (sol.agreement.see_through_ratio > q.max_see_through)
    return fmt("the camera sees through the model at %.0f %% of the robot's pixels (at most %.0f %%): the pose is off",
               sol.agreement.see_through_ratio * 100.0, q.max_see_through * 100.0);
  if (with_uncertainty && sol.uncertainty.valid && (sol.uncertainty.translation_m > q.max_predicted_translation_m ||
                                 sol.uncertainty.rotation_rad > q.max_predicted_rotation_rad))
    return fmt("the predicted uncertainty (1-sigma) is %.2f mm at the camera centre", sol.uncertainty.translation_m * 1e3) +
           fmt(" and %.3f deg, above max_predicted_translation_m %.2f mm", sol.uncertainty.rotation_rad * kRadToDeg,
               q.max_predicted_translation_m * 1e3) +
           fmt(" or max_predicted_rotation_rad %.3f deg: the views do not pin the pose down (the robot's links "
               "disagree); add frames with the robot in other poses",
               q.max_predicted_rotation_rad * kRadToDeg);
  return "";
}

// Copies a solution's figures into the result; the gate decides `converged`.
void fillResult(const Solution& sol, const CalibrationSettings& s, std::size_t frames, CalibrationResult& result)
{
  result.T_base_camera = sol.T;
  result.iterations = sol.iterations;
  result.rescans = sol.rescans;
  result.fitness = sol.fitness;
  result.rmse_m = sol.fit.rmse_m;
  result.inlier_ratio = sol.fit.points > 0 ? static_cast<double>(sol.fit.inliers) / sol.fit.points : 0.0;
  result.source_points = static_cast<int>(sol.source->size());
  result.target_points = static_cast<int>(sol.target->size());
  result.observability = analyseObservability(sol.fit.information, s.quality.weak_observability_ratio);
  result.depth_match_ratio = sol.agreement.match_ratio;
  result.see_through_ratio = sol.agreement.see_through_ratio;
  result.uncertainty = sol.uncertainty;
  result.corrections = sol.corrections;
  result.consistent = gateReason(sol, s, frames, false).empty();
  result.reason = gateReason(sol, s, frames);
  result.converged = result.reason.empty();
}
}  // namespace

CalibrationResult Calibrator::calibrate(const std::vector<CalibrationFrame>& input_frames,
                                        const Eigen::Isometry3d& T_base_camera_guess, CalibrationDebug* debug)
{
  const auto start = Clock::now();
  CalibrationResult result;
  result.T_base_camera_initial = T_base_camera_guess;
  result.T_base_camera = T_base_camera_guess;
  result.frame_count = static_cast<int>(input_frames.size());
  if (input_frames.empty())
    throw InputError("no frames to calibrate");
  const std::vector<CalibrationFrame> frames =
      screenFrames(input_frames, result.warnings, threadCount(settings_.registration.threads));
  auto t0 = Clock::now();
  poseFrames(*model_, impl_->intrinsics, frames, impl_->posed);
  result.ms.forward_kinematics = msSince(t0);

  const auto& r = settings_.registration;
  Eigen::Isometry3d T_start = T_base_camera_guess;
  if (r.start_search)
  {
    t0 = Clock::now();
    T_start = refineStartPose(*model_, impl_->posed, frames, impl_->intrinsics, T_base_camera_guess,
                              threadCount(r.threads));
    result.ms.registration += msSince(t0);
  }
  Solution best = solveFrom(*model_, impl_->sensors, impl_->scans, impl_->posed, frames, settings_, impl_->intrinsics, T_start,
                            settings_.preprocess.crop_margin_m, r.correspondence_schedule_m, r.max_rescans, true,
                            result.ms, debug);
  const FitStatistics initial = best.initial_fit;
  // Good (passing the gate) beats failing, and near the guess beats far from it: 3 good and near, 2 good and far,
  // 1 failing near (its pose is still the likelier one to report), 0 failing far or not registered.
  auto rank = [&](const Solution& sol) {
    if (!sol.ok)
      return 0;
    const bool good = gateReason(sol, settings_, frames.size(), false).empty();
    return (good ? 2 : 0) + (nearGuess(sol.T, T_base_camera_guess) ? 1 : 0);
  };
  int best_rank = rank(best);
  if (best_rank < 3 && r.coarse_init)
  {
    // The guess may be far off (the first solution fails the gate, or passes it far from the guess): try start
    // hypotheses, each with the wide crop and a wide first stage.
    std::vector<double> wide = r.correspondence_schedule_m;
    if (wide.empty() || wide.front() < 0.15)
      wide.insert(wide.begin(), 0.15);
    // The search stops at a good solution near the guess with a low residual or a depth image that agrees
    // (kSettledDepthMatch), or at the second such solution that ends where an earlier one did: two starts that meet
    // have found the basin, whatever the sensor's noise.
    std::vector<Eigen::Isometry3d> good_ends;
    bool done = false;
    // One kind of hypothesis: made (timed with the registration), then tried until the search is done.
    auto tryKind = [&](auto make) {
      if (done)
        return;
      const auto t_make = Clock::now();
      const std::vector<Eigen::Isometry3d> starts = make();
      result.ms.registration += msSince(t_make);
      for (const auto& T_h : starts)
      {
        if (done)
          return;
        ++result.hypotheses;
        Solution candidate = solveFrom(*model_, impl_->sensors, impl_->scans, impl_->posed, frames, settings_,
                                       impl_->intrinsics, T_h, r.coarse_crop_margin_m, wide, r.max_rescans, false,
                                       result.ms, debug);
        const int candidate_rank = rank(candidate);
        const bool met = candidate_rank == 3 && std::any_of(good_ends.begin(), good_ends.end(), [&](const Eigen::Isometry3d& T) {
                           const Eigen::Isometry3d d = T.inverse() * candidate.T;
                           return d.translation().norm() < kSameEndM && Eigen::AngleAxisd(d.linear()).angle() < kSameEndRad;
                         });
        if (candidate_rank == 3)
          good_ends.push_back(candidate.T);
        if (candidate.ok && (candidate_rank > best_rank || (candidate_rank == best_rank && candidate.score() > best.score())))
        {
          best = std::move(candidate);
          best_rank = candidate_rank;
        }
        done = met || (best_rank == 3 && (best.fit.rmse_m < 0.5 * settings_.quality.max_rmse_m ||
                                          best.agreement.match_ratio >= kSettledDepthMatch));
      }
    };
    // Best first, each kind made only when the ones before have not settled it: the robot's templates slid over
    // the depth images, clusters of the cloud, turns and shifts of the guess.
    tryKind([&] { return templateHypotheses(*model_, impl_->posed, frames, impl_->intrinsics, T_base_camera_guess, 6); });
    tryKind([&] { return clusterHypotheses(*model_, impl_->posed[0], frames[0], impl_->intrinsics, T_base_camera_guess, 6); });
    tryKind([&] { return coarseHypotheses(*model_, impl_->posed, frames, impl_->intrinsics, T_base_camera_guess, r, 4); });
    if (best_rank < 2 && frames.size() > 1)
    {
      // Views solved together from a guess where no start passed the gate: each view alone first (linear in the
      // views), then the joint problem from each view's accepted result, best first. One view that cannot be solved (the robot
      // out of its sight, say) then does not spoil the others.
      struct Start
      {
        Eigen::Isometry3d T;
        double score;
      };
      std::vector<Start> starts;
      for (const auto& f : frames)
      {
        const CalibrationResult single = calibrate({f}, T_base_camera_guess);
        result.ms.virtual_scan += single.ms.virtual_scan;
        result.ms.preprocess += single.ms.preprocess;
        result.ms.registration += single.ms.registration;
        if (single.consistent)
          starts.push_back({single.T_base_camera, single.inlier_ratio - single.rmse_m / settings_.quality.max_rmse_m});
      }
      poseFrames(*model_, impl_->intrinsics, frames, impl_->posed);  // the single solves posed one frame each
      std::sort(starts.begin(), starts.end(), [](const Start& a, const Start& b) { return a.score > b.score; });
      for (const auto& start : starts)
      {
        ++result.hypotheses;
        Solution candidate = solveFrom(*model_, impl_->sensors, impl_->scans, impl_->posed, frames, settings_,
                                       impl_->intrinsics, start.T, settings_.preprocess.crop_margin_m,
                                       {r.correspondence_schedule_m.back()}, r.max_rescans, false, result.ms, debug);
        const int candidate_rank = rank(candidate);
        if (candidate_rank > best_rank)
        {
          best = std::move(candidate);
          best_rank = candidate_rank;
          if (best_rank == 3)
            break;
        }
      }
    }
    if (debug)  // the debug clouds belong to the last solve; make them the chosen one's
      solveFrom(*model_, impl_->sensors, impl_->scans, impl_->posed, frames, settings_, impl_->intrinsics, best.T,
                settings_.preprocess.crop_margin_m, {r.correspondence_schedule_m.back()}, 0, false, result.ms, debug);
  }

  fillResult(best, settings_, frames.size(), result);
  result.initial_rmse_m = initial.rmse_m;
  result.initial_inlier_ratio = initial.points > 0 ? static_cast<double>(initial.inliers) / initial.points : 0.0;
  // Both costs on the same clouds, the final solution's: at the result and at the guess.
  if (result.consistent)
  {
    const double gate_m = std::max(settings_.quality.inlier_distance_m, 2.0 * settings_.preprocess.voxel_leaf_m);
    const double at_guess =
        evaluateFit(*best.source, best.target, best.tree, T_base_camera_guess, settings_.quality, gate_m, false)
            .truncated_cost;
    result.consistent = !(best.fit.truncated_cost > at_guess * 1.05 + 1e-9);
    if (!result.consistent)
      result.reason = fmt("the residual got worse than at the initial guess (%.2f mm vs %.2f mm truncated RMS)",
                          std::sqrt(best.fit.truncated_cost) * 1e3, std::sqrt(at_guess) * 1e3);
  }
  result.converged = result.reason.empty();
  if (result.converged && result.observability.weak)
    result.warnings.push_back("weakly observable pose: " + result.observability.weak_direction +
                              " is poorly constrained; add frames with the robot in other poses (multi-frame) or "
                              "choose a pose that does not look like a cylinder from the camera");
  if (result.converged && !nearGuess(result.T_base_camera, T_base_camera_guess))
  {
    const Eigen::Isometry3d d = T_base_camera_guess.inverse() * result.T_base_camera;
    result.warnings.push_back(fmt("the result is %.0f mm and %.1f deg from the initial guess, beyond ",
                                  d.translation().norm() * 1e3, Eigen::AngleAxisd(d.linear()).angle() * kRadToDeg) +
                              fmt("%.0f mm or %.0f deg (twice what the start search is made for): check that it is ",
                                  kNearGuessM * 1e3, kNearGuessRad * kRadToDeg) +
                              "the robot and not another of its kind in view, or give a closer guess");
  }
  result.ms.total = msSince(start);
  return result;
}

void Calibrator::suggestNextPose(const std::vector<CalibrationFrame>& frames, CalibrationResult& result,
                                 const std::vector<std::string>& movable_joints) const
{
  result.next_pose = virtual_sensor_calibration::suggestNextPose(*model_, frames, impl_->intrinsics, settings_.registration,
                                                                 result, settings_.quality.suggestion_step_rad,
                                                                 movable_joints);
}

CalibrationResult Calibrator::track(const CalibrationFrame& frame, const Eigen::Isometry3d& T_base_camera_last,
                                    CalibrationDebug* debug)
{
  const auto start = Clock::now();
  CalibrationResult result;
  result.T_base_camera_initial = T_base_camera_last;
  result.frame_count = 1;
  const std::vector<CalibrationFrame> frames =
      screenFrames({frame}, result.warnings, threadCount(settings_.registration.threads));
  checkIntrinsicsMatchCloud(impl_->intrinsics, *frames[0].cloud, "tracking frame");
  auto t0 = Clock::now();
  impl_->posed.resize(1);
  model_->forwardKinematics(frame.joints, impl_->posed[0]);
  result.ms.forward_kinematics = msSince(t0);
  // From the last pose the last refinement alone follows a small motion of the camera; ICP runs only where the
  // refinement cannot (a cloud that is not an image of the camera).
  const auto& r = settings_.registration;
  std::vector<double> schedule{r.correspondence_schedule_m.back()};
  if (r.projective_refinement && refinable(frames, impl_->intrinsics))
    schedule.clear();
  const Solution sol = solveFrom(*model_, impl_->sensors, impl_->scans, impl_->posed, frames, settings_, impl_->intrinsics,
                                 T_base_camera_last, settings_.preprocess.crop_margin_m, schedule, 0, true, result.ms,
                                 debug);
  fillResult(sol, settings_, 1, result);
  result.initial_rmse_m = sol.initial_fit.rmse_m;
  result.initial_inlier_ratio =
      sol.initial_fit.points > 0 ? static_cast<double>(sol.initial_fit.inliers) / sol.initial_fit.points : 0.0;
  result.ms.total = msSince(start);
  return result;
}

std::vector<int> robotPointIndices(const RobotModel& model, const JointPositions& joints,
                                   const pcl::PointCloud<pcl::PointXYZ>& cloud_camera,
                                   const Eigen::Isometry3d& T_base_camera, double distance_m,
                                   const CameraIntrinsics& intrinsics)
{
  const PosedRobot posed = model.forwardKinematics(joints);
  TriangleScene scene;
  scene.addRobot(model, posed);
  DepthImage depth;
  renderDepth(scene, intrinsics, T_base_camera, true, depth);
  std::vector<int> indices;
  for (std::size_t i = 0; i < cloud_camera.size(); ++i)
  {
    const auto& p = cloud_camera[i];
    int u, v;
    if (!usablePoint(p) || !intrinsics.pixelOf<double>(p.x, p.y, p.z, u, v))
      continue;
    const float zv = depth.depth_m[static_cast<std::size_t>(v) * intrinsics.width + u];
    if (std::isfinite(zv) && std::abs(zv - p.z) < distance_m)
      indices.push_back(static_cast<int>(i));
  }
  return indices;
}

}  // namespace virtual_sensor_calibration
