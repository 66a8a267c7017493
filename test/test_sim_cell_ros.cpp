// Rostest of continuous mode in the simulated cell (test/sim_cell.test): the calibration converges to
// the sim sensor's ground truth, and after the camera is knocked 3 cm / 3 deg while running it
// re-converges to the new pose without a restart. The calibration takes its intrinsics from the sim sensor's
// camera_info (/kinect2/sd/camera_info beside /kinect2/sd/points).
#include "ros_test_helpers.h"

#include "virtual_sensor_calibration/ros/ros_conversions.h"

#include <geometry_msgs/Pose.h>
#include <gtest/gtest.h>

using namespace vsc_test;

namespace
{
tf2_ros::Buffer* g_tf = nullptr;
DiagnosticsWatcher* g_diag = nullptr;

// Waits until base_link -> kinect2_link is within 5 mm / 0.3 deg of `truth`; returns the last error.
bool waitForEstimate(const Eigen::Isometry3d& truth, double timeout_s, PoseError& error, double& elapsed)
{
  const ros::WallTime start = ros::WallTime::now();
  error = {1e9, 1e9};
  while (ros::ok() && (elapsed = (ros::WallTime::now() - start).toSec()) < timeout_s)
  {
    Eigen::Isometry3d T;
    if (lookup(*g_tf, "base_link", "kinect2_link", T))
    {
      error = poseError(T, truth);
      if (error.translation_m < 0.005 && error.rotation_deg < 0.3)
        return true;
    }
    ros::WallDuration(0.25).sleep();
  }
  return false;
}
}  // namespace

TEST(SimulatedCell, ContinuousModeReconvergesAfterKnock)
{
  ros::NodeHandle nh;
  Eigen::Isometry3d truth;
  const ros::WallTime wait_end = ros::WallTime::now() + ros::WallDuration(30.0);
  while (!lookup(*g_tf, "base_link", "kinect2_link_ground_truth", truth) && ros::WallTime::now() < wait_end)
    ros::WallDuration(0.2).sleep();
  ASSERT_TRUE(lookup(*g_tf, "base_link", "kinect2_link_ground_truth", truth)) << "no ground truth from the sim sensor";

  PoseError error;
  double elapsed = 0.0;
  ASSERT_TRUE(waitForEstimate(truth, 45.0, error, elapsed))
      << "no convergence: " << error.translation_m * 1e3 << " mm, " << error.rotation_deg << " deg";
  RecordProperty("converged_after_s", std::to_string(elapsed));
  std::string last;
  EXPECT_TRUE(
      g_diag->waitForValue("calibration", "intrinsics", "from camera_info on /kinect2/sd/camera_info", 10.0, last))
      << last;

  // The knock: 3 cm sideways and 3 deg about a tilted axis through the camera.
  Eigen::Isometry3d knocked = truth;
  knocked.linear() = truth.linear() * Eigen::AngleAxisd(3.0 * vsc::kDegToRad, Eigen::Vector3d(0.3, 1.0, 0.2).normalized()).toRotationMatrix();
  knocked.translation() += Eigen::Vector3d(0.0, 0.03, 0.0);
  // The estimate at the moment of the knock, read before it: tracking may start to follow the knock before the
  // poll below sees the sim sensor's new pose.
  Eigen::Isometry3d before;
  ASSERT_TRUE(lookup(*g_tf, "base_link", "kinect2_link", before));
  EXPECT_GT(poseError(before, knocked).translation_m, 0.02) << "the estimate already sat at the knocked pose";
  ros::Publisher pub = nh.advertise<geometry_msgs::Pose>("/sim_sensor/set_ground_truth", 1, true);
  pub.publish(vsc::poseFromEigen(knocked));
  Eigen::Isometry3d published;
  const ros::WallTime knock_end = ros::WallTime::now() + ros::WallDuration(10.0);
  do
    ros::WallDuration(0.2).sleep();
  while (ros::WallTime::now() < knock_end &&
         !(lookup(*g_tf, "base_link", "kinect2_link_ground_truth", published) &&
           poseError(published, knocked).translation_m < 1e-6));
  ASSERT_LT(poseError(published, knocked).translation_m, 1e-6) << "the sim sensor did not take the new pose";

  EXPECT_TRUE(waitForEstimate(knocked, 60.0, error, elapsed))
      << "no re-convergence after the knock: " << error.translation_m * 1e3 << " mm, " << error.rotation_deg << " deg";
  RecordProperty("reconverged_after_s", std::to_string(elapsed));
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_sim_cell_ros");
  ros::NodeHandle nh;
  ros::AsyncSpinner spinner(1);
  spinner.start();
  tf2_ros::Buffer buffer;
  tf2_ros::TransformListener listener(buffer);
  DiagnosticsWatcher diag(nh);
  g_tf = &buffer;
  g_diag = &diag;
  const int result = RUN_ALL_TESTS();
  spinner.stop();
  return result;
}
