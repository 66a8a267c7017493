<!-- Publishes a saved calibration result as a static transform, without the calibration running: the
     parent_frame -> child_frame transform of a result YAML (written by `rosservice call /calibration/save`
     or the calibrate tool with an output file), on /tf_static. Stop the calibration node first: two publishers of one
     transform conflict.

       roslaunch virtual_sensor_calibration publish_result.launch
       roslaunch virtual_sensor_calibration publish_result.launch result_file:=/path/to/result.yaml

     A file that cannot be read or holds no valid transform is reported with its name, and the launch ends.
-->
<launch>
  <!-- The default is where ~save writes for camera_frame kinect2_link. -->
  <arg name="result_file" default="$(env HOME)/.ros/virtual_sensor_calibration_kinect2_link.yaml"/>
  <!-- One node per result file: give each its own name (for example one per camera). -->
  <arg name="node_name" default="publish_result"/>

  <node pkg="virtual_sensor_calibration" type="publish_result" name="$(arg node_name)" output="screen"
        required="true">
    <param name="result_file" value="$(arg result_file)"/>
  </node>
</launch>
