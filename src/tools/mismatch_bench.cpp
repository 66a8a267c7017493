#include "mismatch_bench.h"

#include "bench_common.h"

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/result_io.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>
#include <sstream>

namespace virtual_sensor_calibration
{
namespace tools
{
namespace
{
/// |estimate - truth| of one kind of estimate where it was asked for (held ones at their held value), and how many
/// of its sigmas that is.
struct EstimateErrors
{
  std::vector<double> error;  ///< in the unit of the report
  std::vector<double> in_sigmas;
  int observed = 0;
  void add(double estimate, double truth, double sigma, double unit, bool was_observed)
  {
    error.push_back(std::abs(estimate - truth) * unit);
    in_sigmas.push_back(sigma > 0.0 ? std::abs(estimate - truth) / sigma : INFINITY);
    observed += was_observed ? 1 : 0;
  }
  /// The fraction of the estimates within k of their sigmas of the truth.
  double within(double k) const
  {
    const auto n = std::count_if(in_sigmas.begin(), in_sigmas.end(), [k](double x) { return x <= k; });
    return in_sigmas.empty() ? 0.0 : static_cast<double>(n) / static_cast<double>(in_sigmas.size());
  }
  Json json() const
  {
    Json j;
    j.add("n", static_cast<int>(error.size()))
        .add("observed", observed)
        .add("median", quantile(error, 0.5))
        .add("p95", quantile(error, 0.95))
        .add("within_1_sigma_rate", within(1.0))
        .add("within_2_sigma_rate", within(2.0));
    return j;
  }
};

/// The errors of every estimate of one kind of group.
struct CorrectionErrors
{
  EstimateErrors depth_offset_mm, depth_scale, joint_offset_deg, time_offset_ms;
  int joints_estimated = 0, joints_total = 0;

  /// The world reports a depth z as S z + O; the calibrator takes a reported z as s z + b, so the truth is
  /// s = 1 / S and b = -O / S.
  void add(const ModelCorrections& c, const sim::RealisticScene& scene, double true_time_offset_s)
  {
    if (c.depth_offset_estimated)
      depth_offset_mm.add(c.depth_offset_m, -scene.depth_offset_m / scene.depth_scale, c.depth_offset_sigma_m, 1e3,
                          c.depth_offset_observed);
    if (c.depth_scale_estimated)
      depth_scale.add(c.depth_scale, 1.0 / scene.depth_scale, c.depth_scale_sigma, 1.0, c.depth_scale_observed);
    if (c.time_offset_estimated)
      time_offset_ms.add(c.time_offset_s, true_time_offset_s, c.time_offset_sigma_s, 1e3, c.time_offset_observed);
    for (const auto& e : c.joints)
    {
      // Scored where estimated: a joint the frames do not observe says so, and the pose change that would help.
      ++joints_total;
      if (!e.estimated)
        continue;
      ++joints_estimated;
      const auto it = scene.joint_offsets_rad.find(e.joint);
      joint_offset_deg.add(e.offset_rad, it == scene.joint_offsets_rad.end() ? 0.0 : it->second, e.sigma_rad,
                           kRadToDeg, true);
    }
  }
  Json json() const
  {
    Json j;
    j.add("depth_offset_error_mm", depth_offset_mm.json())
        .add("depth_scale_error", depth_scale.json())
        .add("joint_offset_error_deg", joint_offset_deg.json())
        .add("joints_estimated_rate", estimatedRate());
    if (!time_offset_ms.error.empty())
      j.add("time_offset_error_ms", time_offset_ms.json());
    return j;
  }
  double estimatedRate() const { return joints_total ? static_cast<double>(joints_estimated) / joints_total : 0.0; }
};

CalibrationSettings withEstimation(CalibrationSettings s, const std::string& list, bool time_offset)
{
  std::stringstream ss(list);
  std::string name;
  while (std::getline(ss, name, ','))
  {
    if (name == "depth_offset")
      s.registration.estimate_depth_offset = true;
    else if (name == "depth_scale")
      s.registration.estimate_depth_scale = true;
    else if (name == "joint_offsets")
      s.registration.estimate_joint_offsets = true;
    else if (!name.empty())
      throw InputError("mismatch estimate: unknown quantity '" + name + "' (depth_offset, depth_scale, joint_offsets)");
  }
  s.registration.estimate_time_offset = time_offset;
  return s;
}

void printRow(std::FILE* text, const char* name, const Samples& s)
{
  std::fprintf(text, "%-22s %6d %7.0f%% %8.0f%% %10.2f %10.2f %10.3f %10.3f %9.0f\n", name, s.n(),
               100.0 * s.rate(s.success), 100.0 * s.rate(s.wrongly_accepted), quantile(s.t_mm, 0.5),
               quantile(s.t_mm, 0.95), quantile(s.r_deg, 0.5), quantile(s.r_deg, 0.95), quantile(s.total, 0.5));
}

void printErrors(std::FILE* text, const char* name, const CorrectionErrors& e)
{
  auto median = [](const EstimateErrors& x) { return quantile(x.error, 0.5); };
  auto p95 = [](const EstimateErrors& x) { return quantile(x.error, 0.95); };
  std::fprintf(text,
               "%-14s depth offset %.2f mm (p95 %.2f, %d of %zu observed, within 2 sigma %.0f%%), depth scale %.3f %% "
               "(p95 %.3f, %d observed), joint offsets %.3f deg (p95 %.3f, %d of %d estimated, within 2 sigma %.0f%%)",
               name, median(e.depth_offset_mm), p95(e.depth_offset_mm), e.depth_offset_mm.observed,
               e.depth_offset_mm.error.size(), 100.0 * e.depth_offset_mm.within(2.0), 100.0 * median(e.depth_scale),
               100.0 * p95(e.depth_scale), e.depth_scale.observed, median(e.joint_offset_deg),
               p95(e.joint_offset_deg), e.joints_estimated, e.joints_total, 100.0 * e.joint_offset_deg.within(2.0));
  if (!e.time_offset_ms.error.empty())
    std::fprintf(text, ", time offset %.2f ms (p95 %.2f, %d of %zu observed, within 2 sigma %.0f%%)",
                 median(e.time_offset_ms), p95(e.time_offset_ms), e.time_offset_ms.observed,
                 e.time_offset_ms.error.size(),
                 100.0 * e.time_offset_ms.within(2.0));
  std::fprintf(text, "\n");
}
}  // namespace

Json runMismatchBench(std::shared_ptr<const RobotModel> model, const sim::RealisticWorld& world,
                      const CalibrationSettings& settings, const MismatchOptions& options, std::FILE* text)
{
  const std::vector<std::string>& names = model->activeJointNames();
  const double distance_m = 0.10, angle_rad = 10.0 * kDegToRad;  // the medium level
  const CalibrationSettings on = withEstimation(settings, options.estimate, false);
  const CalibrationSettings moving_on = withEstimation(settings, options.estimate, true);
  Samples still_off, still_on, moving, zero_off, zero_on;
  CorrectionErrors still_errors, moving_errors, zero_errors;
  std::vector<double> zero_change;  ///< per group: camera error with the estimation on / off
  std::mt19937 rng(options.seed + 3);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const auto start = std::chrono::steady_clock::now();
  for (int g = 0; g < options.groups; ++g)
  {
    const bool paper_mount = g % 4 == 3;
    double distance = 0.0;
    const Eigen::Isometry3d T_true = paper_mount ? paperMountCamera(rng, distance) : randomCamera(rng, distance);
    sim::RealisticScene scene = world.drawScene(options.seed * 139u + 200003u + static_cast<unsigned>(g));
    scene.depth_scale = 1.0 + options.depth_scale_error_max * unit(rng);
    sim::RealisticScene zero = scene;
    zero.depth_offset_m = 0.0;
    zero.depth_scale = 1.0;
    for (auto& j : zero.joint_offsets_rad)
      j.second = 0.0;
    const double dt_true = options.time_offset_max_s * unit(rng);
    std::vector<CalibrationFrame> still, moved, clean;
    for (int f = 0; f < options.frames; ++f)
    {
      const unsigned frame_seed = options.seed + 13000 + static_cast<unsigned>(g * options.frames + f);
      const JointPositions joints = randomJoints(names, rng);
      still.push_back({world.render(scene, joints, T_true, frame_seed).cloud, joints});
      clean.push_back({world.render(zero, joints, T_true, frame_seed).cloud, joints});
      // Moving: the cloud saw the robot at its stamp + dt_true; the joint states give the joints at the stamp.
      JointPositions velocity, seen = joints;
      for (const auto& n : names)
      {
        velocity[n] = options.joint_speed_max * unit(rng);
        seen[n] += velocity[n] * dt_true;
      }
      moved.push_back({world.render(scene, seen, T_true, frame_seed).cloud, joints, velocity});
    }
    const CameraIntrinsics K = fitIntrinsicsFromCloud(*still.front().cloud).intrinsics;
    const Eigen::Isometry3d T_guess = perturb(T_true, distance_m, angle_rad, rng);
    auto solve = [&](const CalibrationSettings& s, const std::vector<CalibrationFrame>& frames) {
      Calibrator calibrator(model, s, K);
      return calibrator.calibrate(frames, T_guess);
    };
    const CalibrationResult r_off = solve(settings, still), r_on = solve(on, still);
    const CalibrationResult r_moving = solve(moving_on, moved);
    const CalibrationResult r_zero_off = solve(settings, clean), r_zero_on = solve(on, clean);
    const Errors e_off = still_off.add(r_off, T_true), e_on = still_on.add(r_on, T_true);
    const Errors e_moving = moving.add(r_moving, T_true);
    const Errors e_zero_off = zero_off.add(r_zero_off, T_true), e_zero_on = zero_on.add(r_zero_on, T_true);
    still_errors.add(r_on.corrections, scene, 0.0);
    moving_errors.add(r_moving.corrections, scene, dt_true);
    zero_errors.add(r_zero_on.corrections, zero, 0.0);
    zero_change.push_back(e_zero_on.t_mm / std::max(1e-6, e_zero_off.t_mm));
    if (options.verbose)
    {
      std::fprintf(stderr,
                   "mismatch group %d camera %.2f m%s, depth offset %.2f mm scale %.4f, dt %.1f ms: off %.2f mm, on %.2f "
                   "mm (b %.2f mm, s %.4f), moving %.2f mm (dt %.1f +- %.1f ms%s), nothing wrong off %.2f on %.2f mm\n",
                   g, distance, paper_mount ? " (paper mount)" : "", scene.depth_offset_m * 1e3, scene.depth_scale,
                   dt_true * 1e3, e_off.t_mm, e_on.t_mm, r_on.corrections.depth_offset_m * 1e3,
                   r_on.corrections.depth_scale, e_moving.t_mm, r_moving.corrections.time_offset_s * 1e3,
                   r_moving.corrections.time_offset_sigma_s * 1e3,
                   r_moving.corrections.time_offset_observed ? "" : ", held", e_zero_off.t_mm, e_zero_on.t_mm);
      for (const auto* r : {&r_off, &r_on, &r_moving, &r_zero_off, &r_zero_on})
        std::fprintf(stderr, "  %s, %d hypotheses, %.0f ms%s%s\n", r->converged ? "converged" : "rejected",
                     r->hypotheses, r->ms.total, r->reason.empty() ? "" : ": ", r->reason.c_str());
      for (const auto& line : correctionsText(r_zero_on.corrections))
        std::fprintf(stderr, "  nothing wrong, on: %s\n", line.c_str());
      for (const auto& e : r_on.corrections.joints)
        std::fprintf(stderr, "  %s true %.3f deg, estimated %s %.3f +- %.3f deg\n", e.joint.c_str(),
                     scene.joint_offsets_rad.at(e.joint) * kRadToDeg, e.estimated ? "yes" : "no ",
                     e.offset_rad * kRadToDeg, e.sigma_rad * kRadToDeg);
    }
    std::cerr << "bench: mismatch group " << g + 1 << "/" << options.groups << "\r" << std::flush;
  }
  if (options.groups > 0)
    std::cerr << "\n";
  const double seconds = msSince(start) * 1e-3;

  Json nothing;
  nothing.add("off", levelJson(zero_off))
      .add("on", levelJson(zero_on))
      .add("camera_error_on_over_off", medianP95(zero_change))
      .add("estimates", zero_errors.json());
  Json out;
  out.add("frames", options.frames)
      .add("groups", options.groups)
      .add("level", "medium")
      .add("depth_scale_error_max", options.depth_scale_error_max)
      .add("time_offset_max_ms", options.time_offset_max_s * 1e3)
      .add("joint_speed_max", options.joint_speed_max)
      .add("off", levelJson(still_off))
      .add("on", levelJson(still_on))
      .add("depth_offset_error_mm", still_errors.depth_offset_mm.json())
      .add("depth_scale_error", still_errors.depth_scale.json())
      .add("joint_offset_error_deg", still_errors.joint_offset_deg.json())
      .add("joints_estimated_rate", still_errors.estimatedRate())
      .add("moving", levelJson(moving))
      .add("moving_estimates", moving_errors.json())
      .add("time_offset_error_ms", moving_errors.time_offset_ms.json())
      .add("nothing_wrong", nothing)
      .add("seconds", seconds);
  if (text)
  {
    std::fprintf(text,
                 "\nmismatch trials (%d groups of %d frames, one camera each, medium guess; depth offset and scale, "
                 "encoder offsets; moving: up to %.2f rad/s a joint, time offset up to %.0f ms)\n",
                 options.groups, options.frames, options.joint_speed_max, options.time_offset_max_s * 1e3);
    std::fprintf(text, "%-22s %6s %8s %9s %10s %10s %10s %10s %9s\n", "solve", "groups", "success", "wrong_acc",
                 "t_med_mm", "t_p95_mm", "r_med_deg", "r_p95_deg", "total_ms");
    printRow(text, "estimation off", still_off);
    printRow(text, "estimation on", still_on);
    printRow(text, "moving, time offset on", moving);
    printRow(text, "nothing wrong, off", zero_off);
    printRow(text, "nothing wrong, on", zero_on);
    printErrors(text, "still:", still_errors);
    printErrors(text, "moving:", moving_errors);
    printErrors(text, "nothing wrong:", zero_errors);
    std::fprintf(text, "nothing wrong: camera error on / off median %.2f (p95 %.2f); %.0f s\n",
                 quantile(zero_change, 0.5), quantile(zero_change, 0.95), seconds);
  }
  return out;
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
