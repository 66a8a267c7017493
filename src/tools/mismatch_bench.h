// The realistic suite's mismatch trials (bench --suite mismatch): groups of frames of one fixed camera in the
// realistic world, whose sensor has a depth offset and a depth scale error and whose robot has encoder offsets,
// solved jointly from the medium level's guess with the estimation of those quantities off and on. Three kinds of
// group share each camera:
// - still: the robot holds still in each frame;
// - moving: the robot moves through each frame, the cloud's stamp is off from the joint states' by a time offset,
//   and the calibrator is given the joint positions and velocities at the cloud's stamp;
// - nothing wrong: the same world without the depth offset, the depth scale error and the encoder offsets.
// Each estimate is scored against the world's true value.
#pragma once

#include "tool_common.h"

#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/settings.h"
#include "virtual_sensor_calibration/sim/realistic_world.h"

#include <cstdio>
#include <memory>
#include <string>

namespace virtual_sensor_calibration
{
namespace tools
{
struct MismatchOptions
{
  int groups = 10;
  int frames = 5;
  unsigned seed = 2026;
  double depth_scale_error_max = 0.002;  ///< the world's depth scale: 1 + U(-max, max) per camera
  double time_offset_max_s = 0.03;  ///< the moving groups' time offset: U(-max, max)
  double joint_speed_max = 0.3;  ///< rad/s (m/s): each joint's velocity in a moving frame, U(-max, max)
  /// What the estimation turns on: any of depth_offset, depth_scale, joint_offsets (the moving groups add
  /// time_offset).
  std::string estimate = "depth_offset,depth_scale,joint_offsets";
  bool verbose = false;
};

/// Returns the DESIGN.md `mismatch` object and prints a table to `text` unless null. `settings` is the pipeline
/// with the estimation off; the estimation turns on what options.estimate names. Throws InputError for an unknown
/// name there.
Json runMismatchBench(std::shared_ptr<const RobotModel> model, const sim::RealisticWorld& world,
                      const CalibrationSettings& settings, const MismatchOptions& options, std::FILE* text);
}  // namespace tools
}  // namespace virtual_sensor_calibration
