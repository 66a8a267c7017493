// The bench on the workloads that users have (bench --suite workloads): robots of a few thousand and of tens of
// thousands of triangles, seen by cameras of 512x424 (Kinect V2), 960x540 (ZED) and 1280x720 (RealSense). Each
// workload renders its own frames (the simulated sensor, the robot's meshes as loaded, the cell around it) and
// calibrates them with the package's pipeline and the paper's in the same run, from the small level's guesses:
// the time per stage, next to each other, and the success.
#pragma once

#include "tool_common.h"

#include "virtual_sensor_calibration/core/settings.h"

#include <cstdio>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
namespace tools
{
struct WorkloadRobot
{
  std::string name;
  std::string urdf;
};

struct WorkloadOptions
{
  std::vector<WorkloadRobot> robots;
  int trials = 6;
  unsigned seed = 2026;
};

/// Runs every robot with every camera. Returns `{"<robot>_<width>x<height>": {...}}` and prints a table to `text`
/// unless null. Throws InputError naming the URDF when a robot cannot be loaded.
Json runWorkloadBench(const WorkloadOptions& options, const CalibrationSettings& settings, std::FILE* text);
}  // namespace tools
}  // namespace virtual_sensor_calibration
