<?xml version="1.0"?>
<!-- A 3-joint arm written for the URDF import tests (not a real robot).
     Unusual names (spaces, dashes, dots, a leading digit, a robot name that is not an
     identifier), a continuous joint, a missing <axis> (URDF default: x), a pitch of
     exactly pi/2, a fixed "elbow housing" with its own mass between two moving joints,
     non-zero inertial rpy with full tensors, a massless sensor frame off the chain,
     <dynamics> on two joints, a rotated tool flange and a world frame offset. -->
<robot name="3-axis arm">
  <link name="world"/>
  <link name="base link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.015"/>
    </inertial>
  </link>
  <joint name="world-fixed" type="fixed">
    <parent link="world"/>
    <child link="base link"/>
    <origin xyz="0.1 -0.05 0.02" rpy="0 0 0.3"/>
  </joint>

  <joint name="1st joint" type="continuous">
    <parent link="base link"/>
    <child link="link-1"/>
    <origin xyz="0 0 0.3" rpy="0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="40" velocity="5"/>
    <dynamics damping="0.25" friction="0.4"/>
  </joint>
  <link name="link-1">
    <inertial>
      <origin xyz="0.01 0.02 -0.05" rpy="0.3 -0.2 0.5"/>
      <mass value="3.2"/>
      <inertia ixx="0.021" ixy="0.001" ixz="-0.002" iyy="0.018" iyz="0.0015" izz="0.012"/>
    </inertial>
  </link>

  <joint name="shoulder.pitch" type="revolute">
    <parent link="link-1"/>
    <child link="link 2"/>
    <origin xyz="0.05 0 0.1" rpy="0 1.5707963267948966 0"/>
    <limit effort="60" lower="-2" upper="2" velocity="3"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="link 2">
    <inertial>
      <origin xyz="0.2 0.01 0" rpy="0 0 0.1"/>
      <mass value="2.1"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.031" iyz="-0.0001" izz="0.03"/>
    </inertial>
  </link>
  <link name="sensor frame"/>
  <joint name="sensor-mount" type="fixed">
    <parent link="link 2"/>
    <child link="sensor frame"/>
    <origin xyz="0.1 0.05 0" rpy="1 0 0"/>
  </joint>
  <joint name="elbow-mount" type="fixed">
    <parent link="link 2"/>
    <child link="elbow housing"/>
    <origin xyz="0.4 0 0" rpy="0.2 -0.3 0.1"/>
  </joint>
  <link name="elbow housing">
    <inertial>
      <origin xyz="0.01 -0.02 0.03" rpy="-0.4 0.7 1.1"/>
      <mass value="0.8"/>
      <inertia ixx="0.0011" ixy="0.0001" ixz="0.00005" iyy="0.0009" iyz="-0.0001" izz="0.0013"/>
    </inertial>
  </link>

  <joint name="elbow joint" type="revolute">
    <parent link="elbow housing"/>
    <child link="link 3"/>
    <origin xyz="0.05 0.02 0" rpy="0 -1.5707963 0.4"/>
    <axis xyz="0 0.6 0.8"/>
    <limit effort="25" lower="-2.5" upper="2.5" velocity="4"/>
  </joint>
  <link name="link 3">
    <inertial>
      <origin xyz="0.15 0 0.01" rpy="0.05 0.1 -0.2"/>
      <mass value="1.3"/>
      <inertia ixx="0.002" ixy="-0.0001" ixz="0.0002" iyy="0.012" iyz="0" izz="0.0115"/>
    </inertial>
  </link>
  <joint name="tool-flange" type="fixed">
    <parent link="link 3"/>
    <child link="tool0"/>
    <origin xyz="0.3 0 0.01" rpy="0 0 1.0"/>
  </joint>
  <link name="tool0"/>
</robot>
