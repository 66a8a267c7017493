// Result files: a YAML record of the calibration, a roslaunch snippet that publishes it with the package's
// publish_result node, and a URDF <joint> snippet for the camera mount.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/robot_model.h"

#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
/// What a result file records. T_parent_child is the published transform (for example
/// base_link -> kinect2_link), which may differ from the result's T_base_camera by the camera's own
/// internal transforms.
struct ResultRecord
{
  std::string parent_frame;
  std::string child_frame;
  Eigen::Isometry3d T_parent_child = Eigen::Isometry3d::Identity();
  bool converged = false;
  double rmse_m = 0.0;
  double inlier_ratio = 0.0;
  int frame_count = 0;
  /// The predicted 1-sigma uncertainty (0 when not predicted, e.g. for unorganized clouds).
  double sigma_translation_m = 0.0;  ///< at the camera centre
  double sigma_rotation_rad = 0.0;
  double sigma_displacement_m = 0.0;  ///< at the robot's own points
  ModelCorrections corrections;
  std::string stamp;  ///< ISO 8601, UTC
};

ResultRecord makeRecord(const CalibrationResult& result, const std::string& parent_frame, const std::string& child_frame,
                        const Eigen::Isometry3d& T_camera_child = Eigen::Isometry3d::Identity());

/// Writes `path` (YAML) plus `path` with .launch and .urdf suffixes replacing .yaml. With `model` and joint
/// offsets estimated in the record, also .joint_offsets.yaml and .joints.urdf (jointOffsetsYaml,
/// correctedJointsUrdf). Each write goes to a temporary file, then is renamed; an existing file is kept as
/// `<file>.bak`. Throws InputError on I/O errors.
void writeResultFiles(const ResultRecord& record, const std::string& path, const RobotModel* model = nullptr);
/// writeResultFiles(), saying what it did in `message` ("saved PARENT -> CHILD to PATH", or "could not save: " and
/// why). False when the files could not be written.
bool saveResultFiles(const ResultRecord& record, const std::string& path, const RobotModel* model, std::string& message);
/// Reads a result YAML. Throws InputError naming the file and what is wrong: a missing key, frames that are
/// empty or equal, a translation that is not finite, a rotation that is not a unit quaternion.
ResultRecord readResultYaml(const std::string& path);

std::string resultYaml(const ResultRecord& record);

/// One line per estimate of `corrections` for a log ("depth offset 2.10 +- 0.31 mm", "joint joint_t offset held at 0
/// (...)"); empty when nothing was estimated.
std::vector<std::string> correctionsText(const ModelCorrections& corrections);

/// "next pose: joint_r +28.6 deg from the pose of frame 2 (camera 1-sigma 0.80 -> 0.55 mm; makes ... observable)";
/// empty for an invalid suggestion.
std::string nextPoseText(const PoseSuggestion& suggestion);
/// A roslaunch file that runs publish_result on the YAML record `yaml_file_name`, found in the directory of
/// the launch file itself ($(dirname)), so the two files can be moved together.
std::string resultLaunchSnippet(const ResultRecord& record, const std::string& yaml_file_name);
std::string resultUrdfSnippet(const ResultRecord& record);
/// True when the record holds at least one estimated joint offset.
bool hasJointOffsets(const ResultRecord& record);
/// The joint offsets on their own (rad, or m for a prismatic joint): value, 1-sigma, and whether the frames
/// observed the joint (held at 0 when not).
std::string jointOffsetsYaml(const ResultRecord& record);
/// A URDF snippet of the joints whose offset was estimated, each origin corrected so that the reported joint
/// position poses the link where the calibration found it: a revolute joint's origin turned by the offset about
/// its axis, a prismatic one's moved along it. Throws InputError for a joint the model lacks.
std::string correctedJointsUrdf(const ResultRecord& record, const RobotModel& model);

/// Atomic text write with a .bak of the previous file.
void writeFileAtomic(const std::string& path, const std::string& content);

}  // namespace virtual_sensor_calibration
