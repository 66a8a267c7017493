// The edge between ROS and the core: message conversions, parameter reading and the log sink.
//
// Parameters are read from a node's private namespace. Each reader logs the value in force with its
// unit, once, and throws InputError naming the parameter, the value and the allowed range when the
// value is out of range or of the wrong type, so a nodelet can refuse to start with that message.
#pragma once

#include "virtual_sensor_calibration/core/common.h"
#include "virtual_sensor_calibration/core/frame_io.h"
#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/core/settings.h"
#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <geometry_msgs/Pose.h>
#include <geometry_msgs/Transform.h>
#include <geometry_msgs/TransformStamped.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <ros/node_handle.h>
#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/PointCloud2.h>

#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
// ---- Clouds --------------------------------------------------------------------------------------------

/// Copies x, y, z of a PointCloud2 (float32 or float64 fields, any other fields ignored; xyzCloudFromRecord in
/// frame_io.h), keeping width and height so an organized cloud stays organized. Throws InputError when the fields
/// are missing or of another type, or the data is shorter than the header says.
pcl::PointCloud<pcl::PointXYZ>::Ptr cloudFromMsg(const sensor_msgs::PointCloud2& msg);

/// cloudFromMsg(), then screenCloud() (frame_io.h): infinite and huge coordinates become NaN. Throws InputError
/// when the message cannot be read, holds fewer than `min_points` usable points, or is not in metres
/// (checkMetricUnits).
ScreenedCloud screenedCloudFromMsg(const sensor_msgs::PointCloud2& msg, std::size_t min_points);

/// Serialises a pcl cloud into a message with the given header.
template <typename PointT>
sensor_msgs::PointCloud2 cloudToMsg(const pcl::PointCloud<PointT>& cloud, const std::string& frame_id,
                                    const ros::Time& stamp);

// ---- Camera intrinsics ---------------------------------------------------------------------------------

/// The intrinsics of the images a camera_info describes: P when calibrated (else K), for the binned
/// region of interest that the camera publishes. Throws InputError naming `what` on an uncalibrated
/// (all-zero) or malformed message.
CameraIntrinsics intrinsicsFromCameraInfo(const sensor_msgs::CameraInfo& msg, const std::string& what);

/// An undistorted camera's camera_info (plumb_bob with zero coefficients, P = [K | 0]).
sensor_msgs::CameraInfo cameraInfoFromIntrinsics(const CameraIntrinsics& intrinsics, const std::string& frame_id,
                                                 const ros::Time& stamp);

// ---- Transforms ----------------------------------------------------------------------------------------

geometry_msgs::Transform transformFromEigen(const Eigen::Isometry3d& T);
Eigen::Isometry3d eigenFromTransform(const geometry_msgs::Transform& t);
geometry_msgs::Pose poseFromEigen(const Eigen::Isometry3d& T);
/// Throws InputError when the pose is not finite or its quaternion is far from unit length.
Eigen::Isometry3d eigenFromPose(const geometry_msgs::Pose& p);
/// T_parent_child as a TransformStamped (header.frame_id = parent, child_frame_id = child).
geometry_msgs::TransformStamped stampedTransform(const Eigen::Isometry3d& T_parent_child, const std::string& parent,
                                                 const std::string& child, const ros::Time& stamp);

// ---- Parameters ----------------------------------------------------------------------------------------

/// Reads every core tunable of parameterTable() that is set in `nh`'s namespace into `settings` and
/// logs every value in force (set or default) with its unit on `logger`. Throws InputError.
void readCoreParameters(const ros::NodeHandle& nh, CalibrationSettings& settings, const std::string& logger);

/// Readers of the node's own parameters. Each logs "name = value unit" and throws InputError when the
/// value is outside [min, max] or of the wrong type.
double readDoubleParam(const ros::NodeHandle& nh, const std::string& name, double default_value, double min_value,
                       double max_value, const std::string& unit, const std::string& logger);
int readIntParam(const ros::NodeHandle& nh, const std::string& name, int default_value, int min_value, int max_value,
                 const std::string& unit, const std::string& logger);
bool readBoolParam(const ros::NodeHandle& nh, const std::string& name, bool default_value, const std::string& logger);
std::string readStringParam(const ros::NodeHandle& nh, const std::string& name, const std::string& default_value,
                            const std::string& logger, const std::vector<std::string>& choices = {});
/// A list of numbers (ints are taken as doubles). Returns false when the parameter is not set.
bool readDoubleListParam(const ros::NodeHandle& nh, const std::string& name, std::vector<double>& out);

/// A map of names to numbers ({joint_a: 0.0, joint_b: 0.5}), logged on `logger` when set. Returns an empty map when the
/// parameter is not set; throws InputError naming it when it is not a map of numbers.
JointPositions readNumberMapParam(const ros::NodeHandle& nh, const std::string& name, const std::string& unit,
                                  const std::string& logger);

/// A pose given as a "x y z roll pitch yaw" string or a list of six numbers (metres, radians, URDF
/// roll-pitch-yaw). Returns false when the parameter is not set; throws InputError when it is malformed.
bool readPoseParam(const ros::NodeHandle& nh, const std::string& name, Eigen::Isometry3d& pose);

/// Warns once about private parameters that are neither in `known` nor core tunables (typos).
void warnUnknownParams(const ros::NodeHandle& nh, const std::vector<std::string>& known, const std::string& logger);

/// Routes the core's log lines to rosconsole (logger name "<package>.core").
void installRosLogSink();

/// `path` with a leading "~/" replaced by $HOME (as a shell would; ROS parameters are not expanded).
std::string expandHome(const std::string& path);

/// The robot model from the URDF in parameter `param` (a relative name is searched up the namespace),
/// package:// URIs resolved through ros::package. `key_used` receives the parameter's full name.
/// Meshes are simplified to `mesh_simplification_m` (RobotModelOptions). Throws InputError naming the parameter
/// when it holds no URDF, or the URDF's own error.
std::shared_ptr<RobotModel> loadRobotModelParam(const ros::NodeHandle& nh, const std::string& param,
                                                const std::string& base_frame, std::string* key_used = nullptr,
                                                double mesh_simplification_m = 0.0);

}  // namespace virtual_sensor_calibration
