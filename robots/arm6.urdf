<?xml version="1.0"?>
<!--
  arm6: a 6-DOF industrial arm in the PUMA-560 mould with a small parallel gripper.
  J1 waist (vertical), J2 shoulder (horizontal, offset 0.25 m to the side of the waist axis),
  J3 elbow (parallel to J2; upper arm 0.43 m; forearm 0.11 m back towards the waist axis and
  2 cm above the elbow axis), spherical wrist J4 roll / J5 pitch / J6 roll (forearm 0.43 m from
  the elbow to the wrist centre, flange face 0.09 m beyond the wrist centre), tool0 at the flange
  face, gripper_base + two prismatic fingers (finger_right_joint mimics finger_left_joint).
  The joint frames are turned the way real URDFs turn them (rpy in the joint origins, axes
  0 0 1 in turned frames, and 0 -1 0 / 0 0 -1 axes), so a DH conversion has work to do.
  At q = 0 the arm is stretched horizontally along +x.  Root link: base_link.
  Allowed collision pairs: robots/arm6.srdf.  Hand-written; primitives only (no meshes).
  See robots/README.md.
-->
<robot name="arm6">

  <!-- Materials (referred to by name in every visual) -->
  <material name="pedestal_grey"><color rgba="0.45 0.45 0.5 1"/></material>
  <material name="turret_red"><color rgba="0.8 0.2 0.15 1"/></material>
  <material name="upper_arm_orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <material name="forearm_blue"><color rgba="0.15 0.45 0.85 1"/></material>
  <material name="wrist_roll_green"><color rgba="0.2 0.7 0.3 1"/></material>
  <material name="wrist_pitch_purple"><color rgba="0.55 0.3 0.75 1"/></material>
  <material name="flange_yellow"><color rgba="0.95 0.85 0.2 1"/></material>
  <material name="gripper_dark"><color rgba="0.2 0.2 0.22 1"/></material>
  <material name="finger_cyan"><color rgba="0.2 0.75 0.8 1"/></material>
  <material name="finger_pink"><color rgba="0.9 0.4 0.6 1"/></material>

  <!-- Fixed pedestal: floor plate + column r = 9 cm, top at z = 0.40 -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.156549" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.6288" ixy="0" ixz="0" iyy="0.6288" iyz="0" izz="0.2754"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.36 0.36 0.03"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.215" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.37"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.36 0.36 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.215" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.37"/></geometry>
    </collision>
  </link>

  <!-- J1 waist: vertical axis; range wider than a full turn (cable-limited +-2 pi) -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="150" velocity="2"/>
  </joint>

  <!-- Turret (z 0.41..0.65 in the world) + shoulder housing along the shoulder axis (r = 8 cm, y from -0.10 to 0.19) -->
  <link name="link_1">
    <inertial>
      <origin xyz="0 0.021979 0.213032" rpy="0 0 0"/>
      <mass value="12"/>
      <inertia ixx="0.1851" ixy="0" ixz="0" iyy="0.1473" iyz="-0.02294" izz="0.08139"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.24"/></geometry>
      <material name="turret_red"/>
    </visual>
    <visual>
      <origin xyz="0 0.045 0.3" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.08" length="0.29"/></geometry>
      <material name="turret_red"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.24"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.045 0.3" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.08" length="0.29"/></geometry>
    </collision>
  </link>

  <!-- J2 shoulder: horizontal, 0.30 m above J1's origin, offset 0.25 m sideways (PUMA d2); axis -y, so positive q2 raises the upper arm -->
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0.25 0.3" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.2" upper="2.2" effort="150" velocity="2"/>
  </joint>

  <!-- Upper arm: 0.43 m between J2 and J3, 10 x 12 cm section, hubs on both axes -->
  <link name="link_2">
    <inertial>
      <origin xyz="0.203544 0 0" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.01643" ixy="0" ixz="0" iyy="0.2282" iyz="0" izz="0.2251"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.075" length="0.1"/></geometry>
      <material name="upper_arm_orange"/>
    </visual>
    <visual>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <geometry><box size="0.43 0.1 0.12"/></geometry>
      <material name="upper_arm_orange"/>
    </visual>
    <visual>
      <origin xyz="0.43 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1"/></geometry>
      <material name="upper_arm_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.075" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.215 0 0" rpy="0 0 0"/>
      <geometry><box size="0.43 0.1 0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.43 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1"/></geometry>
    </collision>
  </link>

  <!-- J3 elbow: parallel to J2; the forearm sits 0.11 m back towards the waist axis (PUMA d3). The frame is turned so that its z is the world -y at q = 0 -->
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.43 -0.11 0" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="80" velocity="2.5"/>
  </joint>

  <!-- Forearm (inner part): elbow hub + 8 x 8 cm beam, centre line 2 cm above the elbow axis (PUMA a3) -->
  <link name="link_3">
    <inertial>
      <origin xyz="0.088606 0.013127 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.005132" ixy="-0.002436" ixz="0" iyy="0.03576" iyz="0" izz="0.03663"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
      <material name="forearm_blue"/>
    </visual>
    <visual>
      <origin xyz="0.135 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.27 0.08 0.08"/></geometry>
      <material name="forearm_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.08"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.135 0.02 0" rpy="0 0 0"/>
      <geometry><box size="0.27 0.08 0.08"/></geometry>
    </collision>
  </link>

  <!-- J4 wrist roll: along the forearm; z of this frame points along the forearm -->
  <joint name="joint_4" type="continuous">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.28 0.02 0" rpy="0 1.5707963267949 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="30" velocity="4"/>
  </joint>

  <!-- Forearm (outer, rolling part): barrel r = 4.5 cm + a yoke of two plates carrying J5; the wrist centre is 0.15 m beyond J4's origin, 0.43 m from the elbow -->
  <link name="link_4">
    <inertial>
      <origin xyz="0 0 0.075978" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.005686" ixy="0" ixz="0" iyy="0.007306" iyz="0" izz="0.003525"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
      <material name="wrist_roll_green"/>
    </visual>
    <visual>
      <origin xyz="0.055 0 0.135" rpy="0 0 0"/>
      <geometry><box size="0.02 0.07 0.1"/></geometry>
      <material name="wrist_roll_green"/>
    </visual>
    <visual>
      <origin xyz="-0.055 0 0.135" rpy="0 0 0"/>
      <geometry><box size="0.02 0.07 0.1"/></geometry>
      <material name="wrist_roll_green"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.055 0 0.135" rpy="0 0 0"/>
      <geometry><box size="0.02 0.07 0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.055 0 0.135" rpy="0 0 0"/>
      <geometry><box size="0.02 0.07 0.1"/></geometry>
    </collision>
  </link>

  <!-- J5 wrist pitch: through the wrist centre, parallel to J3 at q = 0; positive q5 pitches up -->
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0 0 0.15" rpy="0 -1.5707963267949 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="30" velocity="4"/>
  </joint>

  <!-- Wrist pitch body: hub on the J5 axis (1 cm inside the yoke plates) + stub to the flange -->
  <link name="link_5">
    <inertial>
      <origin xyz="0.015488 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.0006235" ixy="0" ixz="0" iyy="0.001075" iyz="0" izz="0.001008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
      <material name="wrist_pitch_purple"/>
    </visual>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="wrist_pitch_purple"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
    </collision>
  </link>

  <!-- J6 flange roll: along the tool direction, written as axis 0 0 -1 (KUKA-style sign: positive q6 turns clockwise seen from behind the flange) -->
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.075 0 0" rpy="0 1.5707963267949 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="20" velocity="5"/>
  </joint>

  <!-- Flange disc r = 4 cm, 1.5 cm thick; z points out of the flange -->
  <link name="link_6">
    <inertial>
      <origin xyz="0 0 0.0075" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001256" ixy="0" ixz="0" iyy="0.0001256" iyz="0" izz="0.00024"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.015"/></geometry>
      <material name="flange_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.015"/></geometry>
    </collision>
  </link>

  <!-- tool0: the flange face (pure frame, z out of the flange) -->
  <joint name="tool0_joint" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.015" rpy="0 0 0"/>
  </joint>

  <link name="tool0"/>

  <joint name="gripper_base_joint" type="fixed">
    <parent link="tool0"/>
    <child link="gripper_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Gripper palm: 12 x 5 x 4 cm; the fingers slide along its x axis -->
  <link name="gripper_base">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0001708" ixy="0" ixz="0" iyy="0.0006667" iyz="0" izz="0.0007042"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.12 0.05 0.04"/></geometry>
      <material name="gripper_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.12 0.05 0.04"/></geometry>
    </collision>
  </link>

  <!-- Finger joints: 0 = closed (1 cm gap between the fingers), 0.04 = fully open -->
  <joint name="finger_left_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="finger_left"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.1"/>
  </joint>

  <link name="finger_left">
    <inertial>
      <origin xyz="0.0125 0 0.031" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.76e-05" ixy="0" ixz="0" iyy="1.594e-05" iyz="0" izz="3.542e-06"/>
    </inertial>
    <visual>
      <origin xyz="0.0125 0 0.031" rpy="0 0 0"/>
      <geometry><box size="0.015 0.025 0.06"/></geometry>
      <material name="finger_cyan"/>
    </visual>
    <collision>
      <origin xyz="0.0125 0 0.031" rpy="0 0 0"/>
      <geometry><box size="0.015 0.025 0.06"/></geometry>
    </collision>
  </link>

  <joint name="finger_right_joint" type="prismatic">
    <parent link="gripper_base"/>
    <child link="finger_right"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.1"/>
    <mimic joint="finger_left_joint" multiplier="1" offset="0"/>
  </joint>

  <link name="finger_right">
    <inertial>
      <origin xyz="-0.0125 0 0.031" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.76e-05" ixy="0" ixz="0" iyy="1.594e-05" iyz="0" izz="3.542e-06"/>
    </inertial>
    <visual>
      <origin xyz="-0.0125 0 0.031" rpy="0 0 0"/>
      <geometry><box size="0.015 0.025 0.06"/></geometry>
      <material name="finger_pink"/>
    </visual>
    <collision>
      <origin xyz="-0.0125 0 0.031" rpy="0 0 0"/>
      <geometry><box size="0.015 0.025 0.06"/></geometry>
    </collision>
  </link>

</robot>
