#include "virtual_sensor_calibration/core/tracker.h"

#include <cstdio>

namespace virtual_sensor_calibration
{
Tracker::Tracker(Calibrator& calibrator, const Eigen::Isometry3d& T_base_camera_initial)
  : calibrator_(calibrator), T_base_camera_(T_base_camera_initial)
{
}

void Tracker::reset(const Eigen::Isometry3d& T_base_camera_initial)
{
  T_base_camera_ = T_base_camera_initial;
  high_residual_frames_ = 0;
  last_accepted_ = false;
  setState(State::Uncalibrated, "reset");
}

void Tracker::resume(const Eigen::Isometry3d& T_base_camera_accepted)
{
  T_base_camera_ = T_base_camera_accepted;
  high_residual_frames_ = 0;
  last_accepted_ = true;
  setState(State::Tracking, "accepted calibration");
}

std::string Tracker::stateName(State state)
{
  switch (state)
  {
    case State::Uncalibrated:
      return "uncalibrated";
    case State::Tracking:
      return "tracking";
    case State::Relocalizing:
      return "relocalizing";
  }
  return "?";
}

void Tracker::setState(State next, const std::string& why)
{
  if (next != state_)
    state_change_ = stateName(state_) + " -> " + stateName(next) + ": " + why;
  state_ = next;
}

CalibrationResult Tracker::update(const CalibrationFrame& frame, CalibrationDebug* debug)
{
  state_change_.clear();
  last_accepted_ = false;
  const auto& t = calibrator_.settings().tracking;
  if (state_ != State::Tracking)
  {
    CalibrationResult result = calibrator_.calibrate({frame}, T_base_camera_, debug);
    if (result.converged)
    {
      T_base_camera_ = result.T_base_camera;
      last_accepted_ = true;
      high_residual_frames_ = 0;
      char why[96];
      std::snprintf(why, sizeof(why), "calibrated, RMSE %.2f mm", result.rmse_m * 1e3);
      setState(State::Tracking, why);
    }
    return result;
  }

  CalibrationResult result = calibrator_.track(frame, T_base_camera_, debug);
  const bool high = !result.converged || result.initial_rmse_m > t.bump_rmse_m;
  if (high)
  {
    if (++high_residual_frames_ >= t.bump_frames)
    {
      high_residual_frames_ = 0;
      char why[128];
      std::snprintf(why, sizeof(why), "residual %.2f mm above %.2f mm for %d frames (camera moved?)",
                    result.initial_rmse_m * 1e3, t.bump_rmse_m * 1e3, t.bump_frames);
      setState(State::Relocalizing, why);
    }
    return result;  // a single high frame is not trusted and does not move the estimate
  }
  high_residual_frames_ = 0;
  // Smooth: move part of the way towards the new estimate (slerp for the rotation).
  const Eigen::Quaterniond q_old(T_base_camera_.linear()), q_new(result.T_base_camera.linear());
  Eigen::Isometry3d smoothed = Eigen::Isometry3d::Identity();
  smoothed.linear() = q_old.slerp(t.smoothing, q_new).toRotationMatrix();
  smoothed.translation() =
      (1.0 - t.smoothing) * T_base_camera_.translation() + t.smoothing * result.T_base_camera.translation();
  T_base_camera_ = smoothed;
  last_accepted_ = true;
  return result;
}

}  // namespace virtual_sensor_calibration
