// The bench on real recorded frames (bench --real DIR): a fixed camera, the robot in several poses, no
// ground truth. Figures from the data alone: repeatability of single-frame results at the robot, split-half
// agreement of multi-frame solves, the residual of the robot's own pixels at the result and at each reference
// pose, the displacement from each reference, and the time.
//
// Layout of DIR (see ../shared/data/real/README.md): camera_info.yaml, reference_poses.yaml (estimates of the
// cloud's optical frame in the robot's base frame), robot/*.urdf, frame_K/{cloud.pcd, joints.yaml,
// robot_mask.png}. The masks are for scoring only, never an input of the calibration.
#pragma once

#include "tool_common.h"

#include "virtual_sensor_calibration/core/settings.h"

#include <string>

namespace virtual_sensor_calibration
{
namespace tools
{
struct RealBenchOptions
{
  unsigned seed = 2026;
  int splits = 3;  ///< split-half partitions of the frames
  int mask_erosion_px = 3;
  bool verbose = false;
  std::string levels = "small,medium";  ///< which levels to run ("zero": from the reference itself)
  bool splits_and_all = true;  ///< also the split-half and all-frames solves
};

/// Runs the small and medium levels on one dataset directory. Returns the JSON object of the dataset
/// (`{"small": R, "medium": R}`) and prints a table to `text` (stdout) unless null. Throws InputError naming the
/// file on a bad layout.
Json runRealBench(const std::string& dir, const CalibrationSettings& settings, const RealBenchOptions& options,
                  std::FILE* text);
}  // namespace tools
}  // namespace virtual_sensor_calibration
