<?xml version="1.0"?>
<!--
  scara: an RRPR SCARA on a column base.  J1, J2 revolute about vertical axes (arms 0.35 / 0.30 m),
  J3 a prismatic quill written with axis 0 0 -1 (positive = down, 0..0.25 m), J4 roll of the quill.
  Root link: base_link.  Hand-written; primitives only (no meshes).  See robots/README.md.
-->
<robot name="scara">

  <!-- Materials (referred to by name in every visual) -->
  <material name="pedestal_grey"><color rgba="0.45 0.45 0.5 1"/></material>
  <material name="link1_orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <material name="link2_blue"><color rgba="0.15 0.45 0.85 1"/></material>
  <material name="quill_steel"><color rgba="0.75 0.75 0.8 1"/></material>
  <material name="tool_green"><color rgba="0.2 0.7 0.3 1"/></material>

  <!-- Fixed column: plate + cylinder r = 10 cm, top at z = 0.40 -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.183795" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.2726" ixy="0" ixz="0" iyy="0.2726" iyz="0" izz="0.09465"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.02"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.38"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.38"/></geometry>
    </collision>
  </link>

  <!-- J1: vertical axis on the column top -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="100" velocity="3"/>
  </joint>

  <!-- Inner arm: 0.35 m between J1 and J2, 10 x 6 cm section, world z 0.41..0.47 -->
  <link name="link_1">
    <inertial>
      <origin xyz="0.151822 0 0.04" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.006884" ixy="0" ixz="0" iyy="0.1013" iyz="0" izz="0.1052"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.06"/></geometry>
      <material name="link1_orange"/>
    </visual>
    <visual>
      <origin xyz="0.175 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.35 0.1 0.06"/></geometry>
      <material name="link1_orange"/>
    </visual>
    <visual>
      <origin xyz="0.35 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.06"/></geometry>
      <material name="link1_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.175 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.35 0.1 0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.35 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.06"/></geometry>
    </collision>
  </link>

  <!-- J2: vertical axis at the end of the inner arm, on its top face -->
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.35 0 0.07" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="50" velocity="3"/>
  </joint>

  <!-- Outer arm: 0.30 m between J2 and the quill, 9 x 6 cm section, world z 0.48..0.54; quill housing r = 5 cm at its end -->
  <link name="link_2">
    <inertial>
      <origin xyz="0.155195 0 0.045093" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.004894" ixy="0" ixz="-0.00295" iyy="0.06185" iyz="0" izz="0.06265"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.06"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <visual>
      <origin xyz="0.15 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.3 0.09 0.06"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <visual>
      <origin xyz="0.3 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.15 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.3 0.09 0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.3 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>

  <!-- J3 quill: vertical; axis 0 0 -1, so positive q3 moves the quill DOWN (0 = top) -->
  <joint name="joint_3" type="prismatic">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.25" effort="200" velocity="0.5"/>
  </joint>

  <!-- Quill (ball-screw spline): cylinder r = 2 cm, 0.40 m long, world z 0.35..0.75 at q3 = 0 -->
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01343" ixy="0" ixz="0" iyy="0.01343" iyz="0" izz="0.0002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.4"/></geometry>
      <material name="quill_steel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.4"/></geometry>
    </collision>
  </link>

  <!-- J4: roll about the quill axis, at the quill's lower end -->
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" effort="10" velocity="6"/>
  </joint>

  <!-- Tool flange r = 3 cm + a 6 x 2 x 3 cm tool block (shows the roll) -->
  <link name="link_4">
    <inertial>
      <origin xyz="0 0 -0.024725" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0001046" ixy="0" ixz="0" iyy="0.0001357" iyz="0" izz="0.0001214"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
      <material name="tool_green"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.06 0.02 0.03"/></geometry>
      <material name="tool_green"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><box size="0.06 0.02 0.03"/></geometry>
    </collision>
  </link>

  <!-- tool0: tool tip, z pointing down (pure frame) -->
  <joint name="tool0_joint" type="fixed">
    <parent link="link_4"/>
    <child link="tool0"/>
    <origin xyz="0 0 -0.055" rpy="3.14159265358979 0 0"/>
  </joint>

  <link name="tool0"/>

</robot>
