<class_libraries>
<library path="lib/libvirtual_sensor_calibration_nodelets">
  <class name="virtual_sensor_calibration/CalibrationNodelet" type="virtual_sensor_calibration::CalibrationNodelet"
         base_class_type="nodelet::Nodelet">
    <description>Markerless camera-to-robot calibration: ICP of the real cloud against a virtual scan of the robot model.</description>
  </class>
</library>
<library path="lib/libvirtual_sensor_calibration_sim_nodelets">
  <class name="virtual_sensor_calibration/SimSensorNodelet" type="virtual_sensor_calibration::SimSensorNodelet"
         base_class_type="nodelet::Nodelet">
    <description>A simulated Kinect V2 in the SIA5 cell, rendering the robot at the latest /joint_states.</description>
  </class>
  <class name="virtual_sensor_calibration/JointMotionNodelet" type="virtual_sensor_calibration::JointMotionNodelet"
         base_class_type="nodelet::Nodelet">
    <description>Publishes /joint_states moving smoothly through waypoints, holding at each.</description>
  </class>
</library>
</class_libraries>
