<?xml version="1.0"?>
<!--
  Performer MK-3s, the three joints of the chapter's eq. (1): a test arm of
  mk3s_control.realarm.rigid_arm.  Lengths [m] are RobotParams' defaults
  (L1 = 0.10 horizontal offset from axis 1 to axis 2, L2 = L3 = 0.25); masses
  [kg] and inertias [kg m^2] are plausible numbers of our own (aluminium links
  with motors), not the maker's.  z is up; joint 1 turns about z, joints 2 and 3
  about the horizontal y axis of their links, theta2 = theta3 = 0 upright.
  The reflected rotor inertia (armature) is not a URDF field; rigid_arm adds it.
-->
<robot name="mk3s">
  <link name="base"/>
  <link name="turret">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.010" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.008"/>
    </inertial>
  </link>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.014" ixy="0" ixz="0" iyy="0.014" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <link name="tool"/>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="turret"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14" upper="3.14" effort="100" velocity="2"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="turret"/>
    <child link="upper_arm"/>
    <origin xyz="0.10 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="100" velocity="2"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14" upper="3.14" effort="100" velocity="2"/>
  </joint>
  <joint name="tool_flange" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
  </joint>
</robot>
