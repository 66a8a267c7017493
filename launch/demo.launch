<!-- The simulated SIA5 cell: a simulated Kinect V2 (in place of the camera and kinect2_bridge), the
     robot moving through a few poses, and the calibration nodelet, all in one nodelet manager.
     The camera really sits at `ground_truth`; the calibration starts from the nominal mount
     (TF frame camera_mount of urdf/sia5_cell.urdf), about 8 cm and 8 deg away, and converges.
     The ground truth is published as base_link -> kinect2_link_ground_truth for comparison.

       roslaunch virtual_sensor_calibration demo.launch rviz:=true
-->
<launch>
  <arg name="rviz" default="false"/>
  <arg name="mode" default="continuous"/>
  <!-- Pose of kinect2_link in base_link, "x y z roll pitch yaw" (m, rad). -->
  <arg name="ground_truth" default="1.07 0.26 0.405 0.0597 0.2857 -3.0658"/>
  <arg name="sensor_rate" default="5.0"/>
  <!-- While the robot holds still, publish the last N rendered clouds again instead of new renders (0: off). -->
  <arg name="replay_frames" default="0"/>
  <arg name="manager" default="vsc_manager"/>
  <!-- Seconds the robot holds each waypoint, and takes to move to the next. -->
  <arg name="hold_time" default="4.0"/>
  <arg name="move_time" default="2.0"/>

  <param name="robot_description" textfile="$(find virtual_sensor_calibration)/urdf/sia5_cell.urdf"/>
  <node pkg="robot_state_publisher" type="robot_state_publisher" name="robot_state_publisher"/>

  <node pkg="nodelet" type="nodelet" name="$(arg manager)" args="manager" output="screen">
    <param name="num_worker_threads" value="2"/>
  </node>

  <node pkg="nodelet" type="nodelet" name="joint_motion" output="screen"
        args="load virtual_sensor_calibration/JointMotionNodelet $(arg manager)">
    <param name="hold_time" value="$(arg hold_time)"/>
    <param name="move_time" value="$(arg move_time)"/>
  </node>

  <node pkg="nodelet" type="nodelet" name="sim_sensor" output="screen"
        args="load virtual_sensor_calibration/SimSensorNodelet $(arg manager)">
    <param name="ground_truth_pose" value="$(arg ground_truth)"/>
    <param name="rate" value="$(arg sensor_rate)"/>
    <param name="replay_frames" value="$(arg replay_frames)"/>
  </node>

  <node pkg="nodelet" type="nodelet" name="calibration" output="screen"
        args="load virtual_sensor_calibration/CalibrationNodelet $(arg manager)">
    <remap from="points" to="/kinect2/sd/points"/>
    <param name="mode" value="$(arg mode)"/>
    <param name="camera_frame" value="kinect2_link"/>
    <param name="cloud_frame" value="kinect2_ir_optical_frame"/>
    <param name="initial_frame" value="camera_mount"/>
  </node>

  <!-- rviz on a copy of config/calibration.rviz with the topics of this launch's namespace
       (scripts/rviz_config.sh writes it to $ROS_HOME/virtual_sensor_calibration/rviz/). -->
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz"
        args="-d $(find virtual_sensor_calibration)/config/calibration.rviz"
        launch-prefix="$(find virtual_sensor_calibration)/scripts/rviz_config.sh --calibration calibration --points /kinect2/sd/points --fixed-frame base_link --"/>
</launch>
