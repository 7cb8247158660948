<?xml version="1.0"?>
<!--
  paper_arm: the 3-DOF case-study arm of Theron, Moreno, Curto and Blanco,
  "Collision Detection through Deconstruction of Articulated Objects" (section 5):
  waist theta1 (vertical axis), shoulder theta2 and elbow theta3 (parallel horizontal axes),
  all revolute in [-pi, pi].  l2 = l3 = 0.5 m.  Cross-sections and the pedestal are our choice.
  Root link: base_link, whose origin is where the waist and shoulder axes meet.
  At q = 0 the arm is stretched horizontally along +x.
  Hand-written; primitives only (no meshes).  See robots/README.md.
-->
<robot name="paper_arm">

  <!-- Materials (referred to by name in every visual) -->
  <material name="pedestal_grey"><color rgba="0.45 0.45 0.5 1"/></material>
  <material name="turret_red"><color rgba="0.8 0.2 0.15 1"/></material>
  <material name="upper_arm_orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <material name="forearm_blue"><color rgba="0.15 0.45 0.85 1"/></material>

  <!-- Root frame = the point where the waist and shoulder axes meet. Fixed pedestal column r = 7 cm below it: z from -0.80 to -0.14 (plate 30 x 30 x 3 cm at the foot) -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 -0.526866" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.9406" ixy="0" ixz="0" iyy="0.9406" iyz="0" izz="0.1037"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.785" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.03"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.455" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.63"/></geometry>
      <material name="pedestal_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.785" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 -0.455" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.63"/></geometry>
    </collision>
  </link>

  <!-- Waist theta1: vertical axis through the origin -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="80" velocity="2"/>
  </joint>

  <!-- Waist turret: short cylinder r = 9 cm, z from -0.13 to -0.05 (1 cm below the upper-arm hub) -->
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.007675" ixy="0" ixz="0" iyy="0.007675" iyz="0" izz="0.01215"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.08"/></geometry>
      <material name="turret_red"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.08"/></geometry>
    </collision>
  </link>

  <!-- Shoulder theta2: horizontal axis through the origin; axis -y, so positive theta2 raises the arm -->
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="80" velocity="2"/>
  </joint>

  <!-- Upper arm: l2 = 0.5 m, 7 x 7 cm section, shoulder hub r = 4 cm -->
  <link name="link_2">
    <inertial>
      <origin xyz="0.218605 0 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.003262" ixy="0" ixz="0" iyy="0.1022" iyz="0" izz="0.1022"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.04" length="0.07"/></geometry>
      <material name="upper_arm_orange"/>
    </visual>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.07 0.07"/></geometry>
      <material name="upper_arm_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.04" length="0.07"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.07 0.07"/></geometry>
    </collision>
  </link>

  <!-- Elbow theta3: parallel to the shoulder axis, at the end of the upper arm -->
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="40" velocity="2.5"/>
  </joint>

  <!-- Forearm: l3 = 0.5 m, 6 x 6 cm section, rounded tip -->
  <link name="link_3">
    <inertial>
      <origin xyz="0.24304 0 0" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.001785" ixy="0" ixz="0" iyy="0.08614" iyz="0" izz="0.08616"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="forearm_blue"/>
    </visual>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.06 0.06"/></geometry>
      <material name="forearm_blue"/>
    </visual>
    <visual>
      <origin xyz="0.5 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="forearm_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.06 0.06"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.5 0 0" rpy="1.5707963267949 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
    </collision>
  </link>

  <!-- tool0: forearm tip (pure frame) -->
  <joint name="tool0_joint" type="fixed">
    <parent link="link_3"/>
    <child link="tool0"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool0"/>

</robot>
