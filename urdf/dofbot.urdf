<?xml version="1.0"?>
<!--
  One Yahboom DoFbot arm, written for pa_bicoop_ros from the numbers in docs/dofbot-arm.md (with their sources).

  Conventions (they differ from the vendor URDF on purpose, which carries CAD artefacts such as a
  1.5 rad base yaw and a 0.0108 rad roll):
    * base_link: x forward (the arm's reach direction at arm_joint1 = 0), y left, z up (REP 103).
    * All joints at zero = the vendor home pose (every servo at 90 degrees): the arm points straight up.
    * arm_joint1 yaws about +z; arm_joint2..4 pitch about +y, so a positive angle tips the arm
      forward (+x); arm_joint5 rolls about the arm axis.
    * grip_joint: 0 = open, 1.5708 = closed (servo 0 .. about 170 degrees through the calibration).
    * tool: the gripping point between the fingertips; z is the approach direction (out of the
      gripper), y the direction in which the fingers close.

  Link lengths: base to joint1 0.06605 and joint1 to shoulder 0.04145 (vendor KDL; shoulder height
  0.1075 agrees with a real unit measured by a public ROS 2 port), shoulder to elbow and elbow to wrist
  pitch 0.08285, wrist pitch to wrist roll 0.07385 (vendor KDL), wrist roll to gripping point 0.0681
  (public ROS 2 port). Reach from the shoulder axis: 0.3076 m. Calibrate a real arm before trusting
  these to the millimetre.

  Masses and inertias are rough estimates (plastic links, small servos) for simulation only.
  Collision geometry is one cylinder per link; the capsule safety checks use the same radii.
-->
<robot name="dofbot">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.03"/>
      <mass value="0.5"/>
      <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0006" iyz="0" izz="0.0008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.033"/>
      <geometry><cylinder radius="0.05" length="0.066"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.033"/>
      <geometry><cylinder radius="0.05" length="0.066"/></geometry>
    </collision>
  </link>

  <joint name="arm_joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.06605" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="1.5" velocity="1.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.02"/>
      <mass value="0.12"/>
      <inertia ixx="0.00004" ixy="0" ixz="0" iyy="0.00004" iyz="0" izz="0.00004"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0207"/>
      <geometry><cylinder radius="0.03" length="0.0415"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0207"/>
      <geometry><cylinder radius="0.03" length="0.0415"/></geometry>
    </collision>
  </link>

  <joint name="arm_joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.04145" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="1.5" velocity="1.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.0414"/>
      <mass value="0.08"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0414"/>
      <geometry><cylinder radius="0.02" length="0.0829"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0414"/>
      <geometry><cylinder radius="0.02" length="0.0829"/></geometry>
    </collision>
  </link>

  <joint name="arm_joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.08285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="1.5" velocity="1.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.0414"/>
      <mass value="0.08"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0414"/>
      <geometry><cylinder radius="0.02" length="0.0829"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0414"/>
      <geometry><cylinder radius="0.02" length="0.0829"/></geometry>
    </collision>
  </link>

  <joint name="arm_joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.08285" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5708" upper="1.5708" effort="1.5" velocity="1.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.037"/>
      <mass value="0.06"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.00003" iyz="0" izz="0.00001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0369"/>
      <geometry><cylinder radius="0.02" length="0.0738"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.0369"/>
      <geometry><cylinder radius="0.02" length="0.0738"/></geometry>
    </collision>
  </link>

  <joint name="arm_joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.07385" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="3.14159" effort="1.0" velocity="1.0"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.02"/>
      <mass value="0.07"/>
      <inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015"/>
      <geometry><box size="0.03 0.05 0.03"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.015"/>
      <geometry><box size="0.03 0.05 0.03"/></geometry>
    </collision>
  </link>

  <!-- One revolute joint stands for the four-bar finger linkage (docs/dofbot-arm.md: enough for kinematics). -->
  <joint name="grip_joint" type="revolute">
    <parent link="link5"/>
    <child link="grip_link"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="1.5708" effort="0.5" velocity="2.0"/>
  </joint>
  <link name="grip_link">
    <inertial>
      <origin xyz="0 0 0.02"/>
      <mass value="0.02"/>
      <inertia ixx="0.000005" ixy="0" ixz="0" iyy="0.000005" iyz="0" izz="0.000002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02"/>
      <geometry><box size="0.02 0.01 0.04"/></geometry>
    </visual>
  </link>

  <joint name="tool_joint" type="fixed">
    <parent link="link5"/>
    <child link="tool"/>
    <origin xyz="0 0 0.0681" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
