// Continuous tracking: warm-started updates with smoothing, and re-calibration after a knock.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"

#include <string>

namespace virtual_sensor_calibration
{
class Tracker
{
public:
  enum class State
  {
    Uncalibrated,  ///< no accepted result yet
    Tracking,      ///< warm-started updates
    Relocalizing   ///< the residual jumped and stayed high: full calibration from the last estimate
  };

  Tracker(Calibrator& calibrator, const Eigen::Isometry3d& T_base_camera_initial);

  /// Processes one frame. Returns the result of this update; `accepted()` tells whether it passed the gate.
  CalibrationResult update(const CalibrationFrame& frame, CalibrationDebug* debug = nullptr);

  /// Back to the start: `T_base_camera_initial` is a guess, and the next update calibrates from it.
  void reset(const Eigen::Isometry3d& T_base_camera_initial);
  /// Tracks on from an estimate accepted elsewhere (a multi-frame calibration): the next update is a
  /// tracking update from it, not a new single-frame calibration.
  void resume(const Eigen::Isometry3d& T_base_camera_accepted);
  State state() const { return state_; }
  static std::string stateName(State state);
  bool accepted() const { return last_accepted_; }
  /// The estimate in force (the last accepted one, or the initial guess).
  const Eigen::Isometry3d& estimate() const { return T_base_camera_; }
  /// Set when the last update changed the state; the text says from what to what and why.
  const std::string& stateChange() const { return state_change_; }

private:
  void setState(State next, const std::string& why);

  Calibrator& calibrator_;
  Eigen::Isometry3d T_base_camera_;
  State state_ = State::Uncalibrated;
  int high_residual_frames_ = 0;
  bool last_accepted_ = false;
  std::string state_change_;
};

}  // namespace virtual_sensor_calibration
