<?xml version="1.0"?>
<!-- A 3-DoF SCARA written by hand: two revolute joints about the vertical and a
     prismatic quill. Its middle link ("link2") is what tests strip of its <inertial>:
     the quill it carries still gives the elbow inertia, so the arm stays valid. -->
<robot name="scara_3dof">
  <link name="base">
    <inertial>
      <origin xyz="0 0 0.2"/>
      <mass value="5.0"/>
      <inertia ixx="0.07" ixy="0" ixz="0" iyy="0.07" iyz="0" izz="0.025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2"/>
      <geometry><cylinder radius="0.08" length="0.4"/></geometry>
    </visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="50" velocity="3"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.175 0 0.025"/>
      <mass value="2.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.021" iyz="0" izz="0.021"/>
    </inertial>
    <visual>
      <origin xyz="0.175 0 0.025"/>
      <geometry><box size="0.40 0.08 0.05"/></geometry>
    </visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.35 0 0.05"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="30" velocity="3"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.15 0 0.02"/>
      <mass value="1.0"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/>
    </inertial>
    <visual>
      <origin xyz="0.15 0 0.02"/>
      <geometry><box size="0.34 0.06 0.04"/></geometry>
    </visual>
  </link>
  <joint name="quill" type="prismatic">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.3 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.2" effort="100" velocity="0.5"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.05"/>
      <mass value="0.5"/>
      <inertia ixx="0.0017" ixy="0" ixz="0" iyy="0.0017" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05"/>
      <geometry><cylinder radius="0.015" length="0.3"/></geometry>
    </visual>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link3"/>
    <child link="tool"/>
    <origin xyz="0 0 -0.1"/>
  </joint>
  <link name="tool"/>
</robot>
