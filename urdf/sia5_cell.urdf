<?xml version="1.0"?>
<!-- MOTOMAN SIA5 cell for virtual_sensor_calibration: the published SIA5D/SIA5F kinematics, with link shapes
     built from primitives of the real links' size (metres, radians). Plain URDF, no xacro. -->
<robot name="motoman_sia5_cell">
  <material name="motoman_blue"><color rgba="0.1 0.3 0.8 1.0"/></material>
  <link name="base_link">
    <visual>
      <origin xyz="-0.031 0 0.09" rpy="0 0 0"/>
      <geometry><box size="0.196 0.218 0.18"/></geometry>
      <material name="motoman_blue"/>
    </visual>
    <visual>
      <origin xyz="-0.154 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.05 0.09 0.07"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="link_s">
    <visual>
      <origin xyz="0 0 -0.038" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.208"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="link_l">
    <visual>
      <origin xyz="0 0 0.0555" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.255"/></geometry>
      <material name="motoman_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.075" length="0.19"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="link_e">
    <visual>
      <origin xyz="0 0 -0.029" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0685" length="0.168"/></geometry>
      <material name="motoman_blue"/>
    </visual>
    <visual>
      <origin xyz="0.07 0 0" rpy="0 0 0"/>
      <geometry><box size="0.14 0.1 0.09"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="link_u">
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.058" length="0.15"/></geometry>
      <material name="motoman_blue"/>
    </visual>
    <visual>
      <origin xyz="0.0725 0 0.06" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.055" length="0.145"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="link_r">
    <visual>
      <origin xyz="-0.048 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.0525" length="0.176"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="link_b">
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.045" length="0.11"/></geometry>
      <material name="motoman_blue"/>
    </visual>
    <visual>
      <origin xyz="0.068 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.04" length="0.136"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="link_t">
    <visual>
      <origin xyz="0.0055 0 0" rpy="0 1.5708 0"/>
      <geometry><cylinder radius="0.04" length="0.011"/></geometry>
      <material name="motoman_blue"/>
    </visual>
  </link>
  <link name="tool0"/>
  <joint name="joint_s" type="revolute">
    <parent link="base_link"/>
    <child link="link_s"/>
    <origin xyz="0 0 0.31" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="100" velocity="3.4907"/>
  </joint>
  <joint name="joint_l" type="revolute">
    <parent link="link_s"/>
    <child link="link_l"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.9199" upper="1.9199" effort="100" velocity="3.4907"/>
  </joint>
  <joint name="joint_e" type="revolute">
    <parent link="link_l"/>
    <child link="link_e"/>
    <origin xyz="0 0 0.27" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" effort="100" velocity="3.4907"/>
  </joint>
  <joint name="joint_u" type="revolute">
    <parent link="link_e"/>
    <child link="link_u"/>
    <origin xyz="0.085 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5708" upper="2.0071" effort="100" velocity="3.4907"/>
  </joint>
  <joint name="joint_r" type="revolute">
    <parent link="link_u"/>
    <child link="link_r"/>
    <origin xyz="0.27 0 0.06" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="100" velocity="3.4907"/>
  </joint>
  <joint name="joint_b" type="revolute">
    <parent link="link_r"/>
    <child link="link_b"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.9199" upper="1.9199" effort="100" velocity="4.0143"/>
  </joint>
  <joint name="joint_t" type="revolute">
    <parent link="link_b"/>
    <child link="link_t"/>
    <origin xyz="0.134 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="100" velocity="6.1087"/>
  </joint>
  <joint name="joint_t-tool0" type="fixed">
    <parent link="link_t"/>
    <child link="tool0"/>
    <origin xyz="0.011 0 0" rpy="-1.570796 -1.570796 -1.570796"/>
  </joint>
  <!-- The cell: the table top under the robot (a frame only, so the calibration registers the robot alone)
       and the nominal camera mount, the usual initial guess for kinect2_link. The camera's own frames come
       from its driver or from the calibration, never from this file. -->
  <link name="table"/>
  <joint name="base_link-table" type="fixed">
    <parent link="base_link"/>
    <child link="table"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
  </joint>
  <link name="camera_mount"/>
  <joint name="base_link-camera_mount" type="fixed">
    <parent link="base_link"/>
    <child link="camera_mount"/>
    <origin xyz="1.02 0.30 0.36" rpy="0 0.175 3.141593"/>
  </joint>
</robot>
