// publish_result: publishes a saved calibration result (the YAML record that ~save and `calibrate --output`
// write) as the static transform parent_frame -> child_frame, on /tf_static, until it is shut down.
//
//   roslaunch virtual_sensor_calibration publish_result.launch result_file:=FILE.yaml
//   rosrun virtual_sensor_calibration publish_result _result_file:=FILE.yaml
//   rosrun virtual_sensor_calibration publish_result FILE.yaml
//
// The file is read by the core's reader (readResultYaml). A file that cannot be read, or that holds no
// valid transform, is reported with its name and what is wrong, and the node exits with status 2.
#include "virtual_sensor_calibration/core/result_io.h"
#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <ros/ros.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include <cstdlib>
#include <memory>
#include <string>

namespace vsc = virtual_sensor_calibration;

namespace
{
constexpr int kExitBadInput = 2;

}  // namespace

int main(int argc, char** argv)
{
  ros::init(argc, argv, "publish_result");  // removes the ROS arguments (remappings, _param:=value) from argv
  if (argc > 2)
  {
    ROS_FATAL("publish_result: at most one argument, the result file (got %d)", argc - 1);
    return kExitBadInput;
  }
  // A file given as the argument is read before the node contacts the master, so a bad one fails at once.
  // The node handle stays alive to the end: the last one to go shuts the node down, and the log with it.
  std::unique_ptr<ros::NodeHandle> pnh;
  std::string result_file = argc == 2 ? argv[1] : "";
  if (result_file.empty())
  {
    pnh = std::make_unique<ros::NodeHandle>("~");
    pnh->getParam("result_file", result_file);
  }
  if (result_file.empty())
  {
    ROS_FATAL("publish_result: no result file: set ~result_file or give the file as the argument");
    return kExitBadInput;
  }
  result_file = vsc::expandHome(result_file);

  vsc::ResultRecord record;
  try
  {
    record = vsc::readResultYaml(result_file);
  }
  catch (const std::exception& e)
  {
    ROS_FATAL("publish_result: %s", e.what());
    return kExitBadInput;
  }
  if (!record.converged)
    ROS_WARN("publish_result: result file '%s' records a result that did not converge", result_file.c_str());

  tf2_ros::StaticTransformBroadcaster broadcaster;
  broadcaster.sendTransform(
      vsc::stampedTransform(record.T_parent_child, record.parent_frame, record.child_frame, ros::Time::now()));
  ROS_INFO("publish_result: %s -> %s: %s (from '%s', calibrated %s, RMSE %.2f mm)", record.parent_frame.c_str(),
           record.child_frame.c_str(), vsc::describePose(record.T_parent_child).c_str(), result_file.c_str(),
           record.stamp.empty() ? "at an unknown time" : record.stamp.c_str(), record.rmse_m * 1e3);
  ros::spin();
  return 0;
}
