// Reading the offline inputs: PCD clouds and joint-state YAML (the `rostopic echo` format).
#pragma once

#include "virtual_sensor_calibration/common.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
/// Loads a PCD with float x y z fields (ascii, binary or binary_compressed; organized or not).
/// Throws InputError naming the file when it cannot be read, has no x y z, or has no finite point.
pcl::PointCloud<pcl::PointXYZ>::Ptr loadCloudPcd(const std::string& path);

/// Reads `name: [...]` and `position: [...]` (other keys ignored; a `header:` and a trailing `---` are fine).
/// Throws InputError naming the file on missing keys, lengths that differ or non-finite positions.
JointPositions loadJointsYaml(const std::string& path);

/// The `rostopic echo` form of a joint state.
std::string jointsYaml(const std::vector<std::string>& names, const std::vector<double>& positions);

/// Throws InputError naming `what` and every joint that the model does not know.
void checkJointNames(const JointPositions& joints, const std::vector<std::string>& known_joints, const std::string& what);

}  // namespace virtual_sensor_calibration
