<?xml version="1.0"?>
<!-- The seed paper's two-link arm as a URDF: two 1.5 m aluminium tubes (30 x 1.5 mm) with revolute joints about z
     and a 0.1 kg tool at the tip. Inertials are those of rigid tubes; flexwarp can make any link a flexible beam
     (the beam's own distributed mass then replaces the link's inertial). -->
<robot name="two_link">
  <link name="base_link"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.75 0 0" rpy="0 0 0"/>
      <mass value="0.5439274980609029"/>
      <inertia ixx="0.00011075723679265128" ixy="0" ixz="0" iyy="0.10204178450481562" iyz="0" izz="0.10204178450481562"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.75 0 0" rpy="0 0 0"/>
      <mass value="0.5439274980609029"/>
      <inertia ixx="0.00011075723679265128" ixy="0" ixz="0" iyy="0.10204178450481562" iyz="0" izz="0.10204178450481562"/>
    </inertial>
  </link>
  <link name="tool">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="joint1" type="continuous">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="10" velocity="10"/>
    <dynamics damping="0.0"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="link2"/>
    <child link="tool"/>
    <origin xyz="1.5 0 0" rpy="0 0 0"/>
  </joint>
</robot>
