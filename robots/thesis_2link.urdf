<?xml version="1.0"?>
<!--
  The 2-link arm of the thesis simulations (Ch. 3.4, 4.5; SPEC.md section 5).

  Two revolute joints in a vertical plane. The fixed joint `plane` turns the
  arm's frame by +90 deg about world x, so the joint axes (local z) are
  horizontal and local y points up: q1 is measured from the horizontal and
  gravity (Pinocchio's default, 9.81 m/s^2 along -world z) acts along -y,
  giving the cos q1 / cos(q1 + q2) gravity terms of (3.45).

  m1 = 6.5225 kg, m2 = 2.0458 kg, l1 = l2 = 0.26 m, lc1 = 0.0983 m,
  lc2 = 0.0229 m, I1 = 0.1213 kg m^2, I2 = 0.0116 kg m^2 about each centre
  of mass (izz). The out-of-plane moments (ixx, iyy = 0.6 izz) do not enter
  the planar dynamics; they are chosen so each tensor is positive definite
  and meets the triangle inequality.
-->
<robot name="thesis_2link">
  <material name="grey"><color rgba="0.6 0.6 0.65 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>

  <link name="world"/>

  <joint name="plane" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.0983 0 0" rpy="0 0 0"/>
      <mass value="6.5225"/>
      <inertia ixx="0.07278" ixy="0" ixz="0" iyy="0.07278" iyz="0" izz="0.1213"/>
    </inertial>
    <visual>
      <origin xyz="0.13 0 0" rpy="0 0 0"/>
      <geometry><box size="0.26 0.04 0.04"/></geometry>
      <material name="blue"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.26 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="1000" velocity="100"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.0229 0 0" rpy="0 0 0"/>
      <mass value="2.0458"/>
      <inertia ixx="0.00696" ixy="0" ixz="0" iyy="0.00696" iyz="0" izz="0.0116"/>
    </inertial>
    <visual>
      <origin xyz="0.13 0 0" rpy="0 0 0"/>
      <geometry><box size="0.26 0.03 0.03"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="tool" type="fixed">
    <parent link="link2"/>
    <child link="tool_link"/>
    <origin xyz="0.26 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool_link"/>
</robot>
