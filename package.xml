<?xml version="1.0"?>
<package format="2">
  <name>virtual_sensor_calibration</name>
  <version>0.1.0</version>
  <description>
    Markerless extrinsic calibration of a 3D camera against an industrial robot: a virtual sensor
    measures the robot model posed from /joint_states, and ICP registers the real cloud to it.
  </description>
  <maintainer email="maintainers@virtual-sensor-calibration.org">virtual_sensor_calibration maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <depend>roscpp</depend>
  <depend>nodelet</depend>
  <depend>pluginlib</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_eigen</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>std_srvs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>diagnostic_updater</depend>
  <depend>pcl_conversions</depend>
  <depend>roslib</depend>
  <depend>libpcl-all-dev</depend>
  <depend>eigen</depend>
  <depend>urdfdom</depend>
  <depend>urdfdom_headers</depend>
  <depend>assimp</depend>
  <depend>yaml-cpp</depend>
  <depend>libopencv-dev</depend>
  <!-- meshoptimizer (mesh_simplification_m) is optional: Debian 12's libmeshoptimizer-dev, installed by
       scripts/install_deps.sh; it has no rosdep key, and without it the package's own simplifier serves (fewer
       triangles go for the same error). -->

  <exec_depend>rviz</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <!-- The command-line tools used with the package (rosrun, roslaunch, rosparam, rosservice call, rostopic
       echo of /tf_static). -->
  <exec_depend>rosbash</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosparam</exec_depend>
  <exec_depend>rosservice</exec_depend>
  <exec_depend>rostopic</exec_depend>
  <depend>tf2_msgs</depend>
  <depend>rosbag_storage</depend>
  <!-- scripts/plot_bench.py draws the charts of the JSON of bench -->
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>rosunit</test_depend>
  <test_depend>gtest</test_depend>

  <export>
    <nodelet plugin="${prefix}/nodelet_plugins.xml"/>
  </export>
</package>
