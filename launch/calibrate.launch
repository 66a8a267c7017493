<!-- Calibrates a Kinect V2 watching the MOTOMAN SIA5 in the real cell.

     Needs: the robot driver publishing /joint_states, kinect2_bridge publishing /kinect2/sd/points
     (frame kinect2_ir_optical_frame) and the camera's own frames kinect2_link -> kinect2_rgb_optical_frame
     -> kinect2_ir_optical_frame (start the bridge with publish_tf:=true). Publishes base_link -> kinect2_link.

       roslaunch virtual_sensor_calibration calibrate.launch rviz:=true
       rosservice call /calibration/calibrate     # recalibrate now (multi-frame: frames_per_calibration)
       rosservice call /calibration/save          # result YAML + launch and URDF snippets

     The initial guess: `initial_pose`, the pose of the CLOUD's frame (kinect2_ir_optical_frame) in
     base_link as "x y z roll pitch yaw" (m, rad), or `initial_frame`, a TF frame at the guessed pose
     of kinect2_link (for example camera_mount of urdf/sia5_cell.urdf). The default is the nominal
     mount: kinect2_link at (1.02, 0.30, 0.36), rpy (0, 0.175, pi).

     Several cameras on one master: one instance per camera, each in its own namespace, with its own
     frames, for example
       roslaunch virtual_sensor_calibration calibrate.launch camera:=left robot_state_publisher:=false \
           points:=/kinect2_left/sd/points camera_frame:=kinect2_left_link cloud_frame:=kinect2_left_ir_optical_frame \
           initial_pose:="..."
       (and the same with right), each on the machine its camera is plugged into.
-->
<launch>
  <!-- Namespace of this camera's instance (several cameras: one namespace each, for example camera:=left
       gives /left/calibration/calibrate). -->
  <arg name="camera" default="/"/>
  <arg name="points" default="/kinect2/sd/points"/>
  <arg name="joint_states" default="/joint_states"/>
  <arg name="camera_frame" default="kinect2_link"/>
  <arg name="cloud_frame" default="kinect2_ir_optical_frame"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="initial_pose" default=""/>
  <arg name="initial_frame" default="camera_mount"/>
  <arg name="mode" default="continuous"/>
  <arg name="frames_per_calibration" default="1"/>
  <!-- Empty: ~/.ros/virtual_sensor_calibration_<camera_frame>.yaml -->
  <arg name="result_file" default=""/>
  <!-- Load the URDF into robot_description here (false: it is already on the parameter server). -->
  <arg name="load_robot_description" default="true"/>
  <arg name="urdf" default="$(find virtual_sensor_calibration)/urdf/sia5_cell.urdf"/>
  <!-- Publish the robot's TF from the URDF (false when the robot's own launch already does). -->
  <arg name="robot_state_publisher" default="true"/>
  <!-- Empty: a standalone nodelet. Otherwise the name of a running nodelet manager to load into. -->
  <arg name="manager" default=""/>
  <arg name="rviz" default="false"/>
  <!-- The calibration node's name, for rviz (relative names resolve in the namespace of the rviz node). -->
  <arg name="rviz_calibration_node" value="$(eval camera.rstrip('/') + '/calibration')"/>

  <param if="$(arg load_robot_description)" name="robot_description" textfile="$(arg urdf)"/>
  <node if="$(arg robot_state_publisher)" pkg="robot_state_publisher" type="robot_state_publisher"
        name="robot_state_publisher"/>

  <group ns="$(arg camera)">
    <node pkg="nodelet" type="nodelet" name="calibration" output="screen"
          args="$(eval 'standalone virtual_sensor_calibration/CalibrationNodelet' if manager == '' else 'load virtual_sensor_calibration/CalibrationNodelet ' + manager)">
      <remap from="points" to="$(arg points)"/>
      <remap from="joint_states" to="$(arg joint_states)"/>
      <param name="robot_description" value="/robot_description"/>
      <param name="base_frame" value="$(arg base_frame)"/>
      <param name="camera_frame" value="$(arg camera_frame)"/>
      <param name="cloud_frame" value="$(arg cloud_frame)"/>
      <param if="$(eval initial_pose != '')" name="initial_pose" value="$(arg initial_pose)"/>
      <param if="$(eval initial_pose == '')" name="initial_frame" value="$(arg initial_frame)"/>
      <param name="mode" value="$(arg mode)"/>
      <param name="frames_per_calibration" value="$(arg frames_per_calibration)"/>
      <param if="$(eval result_file != '')" name="result_file" value="$(arg result_file)"/>
    </node>
  </group>

  <!-- rviz on a copy of config/calibration.rviz with this instance's topics (scripts/rviz_config.sh writes
       it to $ROS_HOME/virtual_sensor_calibration/rviz/). -->
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="$(anon rviz)"
        args="-d $(find virtual_sensor_calibration)/config/calibration.rviz"
        launch-prefix="$(find virtual_sensor_calibration)/scripts/rviz_config.sh --calibration $(arg rviz_calibration_node) --points $(arg points) --fixed-frame $(arg base_frame) --"/>
</launch>
