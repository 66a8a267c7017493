// The fixture writer: simulated frames as the files that `calibrate`, the gtests and the rostests read
// (test/data/, `make fixtures`, the `simulate` tool).
//
// Files of a fixture named N in a directory D:
//   D/N_k.pcd        the organized cloud of frame k, in the camera's optical frame (binary or binary_compressed)
//   D/N_k.yaml       the joint positions of frame k (`name:` / `position:`, rad or m)
//   D/N_truth.yaml   the ground truth: the pose of the cloud's optical frame in the robot's base frame
#pragma once

#include "virtual_sensor_calibration/sim/kinect_simulator.h"

#include <Eigen/Geometry>

#include <cstddef>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
/// What one written frame holds.
struct FixtureFrameCounts
{
  std::size_t returns = 0;  ///< pixels with a finite depth
  std::size_t robot = 0;    ///< pixels whose return comes from the robot
};

/// Writes `<stem>.pcd` and `<stem>.yaml` for one simulated frame at the joint positions `positions` (in the order of
/// `names`). Throws InputError naming the file that cannot be written.
FixtureFrameCounts writeFixtureFrame(const SimulatedFrame& frame, const std::vector<std::string>& names,
                                     const std::vector<double>& positions, const std::string& stem, bool compressed);

/// The ground-truth file's text: T_base_camera (the optical frame) as translation, quaternion and roll-pitch-yaw,
/// with the seed and whether the sensor's noise was on.
std::string fixtureTruthYaml(const std::string& base_frame, const Eigen::Isometry3d& T_base_camera, unsigned seed,
                             bool noise);

/// Writes `cloud` to `path` as a binary (or binary_compressed) PCD; throws InputError naming the file when it cannot
/// be written.
void writeFixtureCloud(const std::string& path, const pcl::PointCloud<pcl::PointXYZ>& cloud, bool compressed);

/// Writes `text` to `path`; throws InputError naming the file when it cannot be written.
void writeFixtureText(const std::string& path, const std::string& text);

}  // namespace virtual_sensor_calibration
