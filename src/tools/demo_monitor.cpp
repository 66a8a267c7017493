// demo_monitor: follows the calibration of the simulated cell against its ground truth.
//
// Looks up TF ~base_frame -> ~estimate_frame (the calibration's output, kinect2_link) and
// ~base_frame -> ~ground_truth_frame (published by the sim sensor), prints the error in mm and deg
// once a second, and exits 0 as soon as the error has been within ~translation_tolerance (m) and
// ~rotation_tolerance (deg) for ~settle_checks checks in a row; exits 1 with the reason after
// ~timeout (s).

#include "virtual_sensor_calibration/core/common.h"

#include <ros/ros.h>
#include <tf2_eigen/tf2_eigen.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <string>

namespace
{
const char* kLogger = "demo_monitor";

template <typename T>
T param(ros::NodeHandle& pnh, const std::string& name, const T& fallback)
{
  T value = fallback;
  pnh.param(name, value, fallback);
  return value;
}
}  // namespace

int main(int argc, char** argv)
{
  ros::init(argc, argv, "demo_monitor");
  ros::NodeHandle nh, pnh("~");
  const std::string base = param<std::string>(pnh, "base_frame", "base_link");
  const std::string estimate = param<std::string>(pnh, "estimate_frame", "kinect2_link");
  const std::string truth = param<std::string>(pnh, "ground_truth_frame", "kinect2_link_ground_truth");
  const double timeout_s = param(pnh, "timeout", 120.0);
  const double tol_m = param(pnh, "translation_tolerance", 0.005);
  const double tol_deg = param(pnh, "rotation_tolerance", 0.3);
  const int settle = param(pnh, "settle_checks", 3);

  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer);
  const ros::WallTime start = ros::WallTime::now();
  ROS_INFO_NAMED(kLogger, "watching %s -> %s against %s -> %s; pass: within %.1f mm and %.2f deg, limit %.0f s",
                 base.c_str(), estimate.c_str(), base.c_str(), truth.c_str(), tol_m * 1e3, tol_deg, timeout_s);
  int good = 0;
  std::string last = "no transform seen yet";
  ros::WallRate rate(1.0);
  while (ros::ok())
  {
    const double elapsed = (ros::WallTime::now() - start).toSec();
    if (elapsed > timeout_s)
    {
      ROS_ERROR_NAMED(kLogger, "FAILED: not within %.1f mm and %.2f deg after %.0f s (last: %s)", tol_m * 1e3, tol_deg,
                      timeout_s, last.c_str());
      return 1;
    }
    try
    {
      const Eigen::Isometry3d T_base_est = tf2::transformToEigen(buffer.lookupTransform(base, estimate, ros::Time(0)));
      const Eigen::Isometry3d T_base_true = tf2::transformToEigen(buffer.lookupTransform(base, truth, ros::Time(0)));
      const double dt_m = (T_base_est.translation() - T_base_true.translation()).norm();
      const double dr_deg =
          virtual_sensor_calibration::rotationAngleRad(T_base_est.linear(), T_base_true.linear()) *
          virtual_sensor_calibration::kRadToDeg;
      char text[160];
      std::snprintf(text, sizeof(text), "error %.1f mm, %.2f deg", dt_m * 1e3, dr_deg);
      last = text;
      ROS_INFO_NAMED(kLogger, "t = %5.1f s: %s", elapsed, text);
      good = dt_m <= tol_m && dr_deg <= tol_deg ? good + 1 : 0;
      if (good >= settle)
      {
        ROS_INFO_NAMED(kLogger, "PASSED after %.1f s: %s", elapsed, text);
        return 0;
      }
    }
    catch (const tf2::TransformException& e)
    {
      last = e.what();
      ROS_INFO_THROTTLE_NAMED(5.0, kLogger, "t = %5.1f s: waiting for TF (%s)", elapsed, e.what());
    }
    rate.sleep();
  }
  return 2;
}
