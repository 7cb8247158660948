<?xml version="1.0"?>
<!--
  planar_2r: two revolute joints with parallel vertical (+z) axes.
  Links 0.5 m and 0.4 m, all in the plane z = 0.30 above a fixed pedestal.
  Root link: base_link.  Hand-written; primitives only (no meshes).
  See robots/README.md for the sketch, joint table and intended use.
-->
<robot name="planar_2r">

  <!-- Materials (referred to by name in every visual) -->
  <material name="pedestal_grey"><color rgba="0.45 0.45 0.5 1"/></material>
  <material name="link1_orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <material name="link2_blue"><color rgba="0.15 0.45 0.85 1"/></material>

  <!-- Fixed pedestal: plate + column, top at z = 0.25 (2 cm below the links) -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.099977" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.07669" ixy="0" ixz="0" iyy="0.07669" iyz="0" izz="0.05205"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.02"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.23"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.02"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.23"/></geometry>
    </collision>
  </link>

  <!-- J1: vertical axis at the pedestal top, link plane z = 0.30 -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="60" velocity="2.5"/>
  </joint>

  <!-- link_1: 0.5 m between axes, 6 x 6 cm section, hub r = 3.5 cm on its joint -->
  <link name="link_1">
    <inertial>
      <origin xyz="0.221576 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.001201" ixy="0" ixz="0" iyy="0.0502" iyz="0" izz="0.0502"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="link1_orange"/>
    </visual>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.06 0.06"/></geometry>
      <material name="link1_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.06 0.06"/></geometry>
    </collision>
  </link>

  <!-- J2: vertical axis at the end of link_1 -->
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="30" velocity="2.5"/>
  </joint>

  <!-- link_2: 0.4 m between axes, 6 x 6 cm section, hub r = 3.5 cm on its joint -->
  <link name="link_2">
    <inertial>
      <origin xyz="0.193343 0 0" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.0009502" ixy="0" ixz="0" iyy="0.03112" iyz="0" izz="0.03111"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <geometry><box size="0.4 0.06 0.06"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <visual>
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <geometry><box size="0.4 0.06 0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
    </collision>
  </link>

  <!-- tool0: the tip of the last link (pure frame) -->
  <joint name="tool0_joint" type="fixed">
    <parent link="link_2"/>
    <child link="tool0"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool0"/>

</robot>
