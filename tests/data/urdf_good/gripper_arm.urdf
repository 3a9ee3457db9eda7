<?xml version="1.0"?>
<!-- A 5-joint arm with a gripper, written for the URDF import tests (not a real robot).
     Two consecutive fixed frames between moving joints (one of them pitching by exactly
     pi/2, so the composed origin sits at gimbal lock), a rotated fixed base mount, a
     camera with its own pan joint hanging off the middle of the chain, and a gripper
     whose two revolute fingers (one a <mimic>) and prismatic slider stay off the chain
     and are locked at 0; the tool centre point is behind two fixed joints. -->
<robot name="gripper_arm">
  <link name="world"/>
  <joint name="base_mount" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0.2 0.1 0.05" rpy="0.02 -0.01 1.2"/>
  </joint>
  <link name="base">
    <inertial>
      <mass value="5"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.08"/>
    </inertial>
  </link>

  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="l1"/>
    <origin xyz="0 0 0.25"/>
    <axis xyz="0 0 1"/>
    <limit effort="120" lower="-3" upper="3" velocity="2"/>
    <dynamics damping="1.5" friction="2"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0 0.02 -0.04" rpy="0 0 0.7"/>
      <mass value="4"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.028" iyz="0.002" izz="0.015"/>
    </inertial>
  </link>

  <joint name="j2" type="revolute">
    <parent link="l1"/>
    <child link="l2"/>
    <origin xyz="0 0.08 0.05" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="120" lower="-2" upper="2" velocity="2"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0.18 0 0.01" rpy="0.1 0.2 0.3"/>
      <mass value="3"/>
      <inertia ixx="0.006" ixy="0.001" ixz="0" iyy="0.04" iyz="0" izz="0.041"/>
    </inertial>
  </link>
  <joint name="l2_frame_a" type="fixed">
    <parent link="l2"/>
    <child link="l2a"/>
    <origin xyz="0.35 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="l2a"/>
  <joint name="l2_frame_b" type="fixed">
    <parent link="l2a"/>
    <child link="l2b"/>
    <origin xyz="0 0.01 0.02" rpy="0 0 0.6"/>
  </joint>
  <link name="l2b">
    <inertial>
      <origin xyz="0 0 0.01"/>
      <mass value="0.4"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0006"/>
    </inertial>
  </link>

  <joint name="j3" type="continuous">
    <parent link="l2b"/>
    <child link="l3"/>
    <origin xyz="0.02 0 0.03" rpy="0.3 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="60" velocity="4"/>
    <dynamics damping="0.3" friction="0.5"/>
  </joint>
  <link name="l3">
    <inertial>
      <origin xyz="0.1 0.01 0" rpy="0 -0.4 0"/>
      <mass value="2"/>
      <inertia ixx="0.003" ixy="0" ixz="0.0002" iyy="0.015" iyz="0" izz="0.014"/>
    </inertial>
  </link>
  <joint name="camera_mount" type="fixed">
    <parent link="l3"/>
    <child link="camera_bracket"/>
    <origin xyz="0.05 0.04 0.03" rpy="0 0.5 0"/>
  </joint>
  <link name="camera_bracket">
    <inertial>
      <origin xyz="0 0 0.01"/>
      <mass value="0.1"/>
      <inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.00002" iyz="0" izz="0.00003"/>
    </inertial>
  </link>
  <joint name="camera_pan" type="continuous">
    <parent link="camera_bracket"/>
    <child link="camera"/>
    <origin xyz="0 0 0.02" rpy="0 0 0.2"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="camera">
    <inertial>
      <origin xyz="0.02 0 0.01" rpy="0.1 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="0.00012"/>
    </inertial>
  </link>

  <joint name="j4" type="revolute">
    <parent link="l3"/>
    <child link="l4"/>
    <origin xyz="0.3 0 0" rpy="0 0 -0.5"/>
    <axis xyz="0 1 0"/>
    <limit effort="30" lower="-2" upper="2" velocity="3"/>
  </joint>
  <link name="l4">
    <inertial>
      <origin xyz="0.05 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="j5" type="revolute">
    <parent link="l4"/>
    <child link="l5"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0.6 0 0.8"/>
    <limit effort="30" lower="-3" upper="3" velocity="3"/>
  </joint>
  <link name="l5">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
  </link>

  <joint name="gripper_mount" type="fixed">
    <parent link="l5"/>
    <child link="gripper_base"/>
    <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <link name="gripper_base">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0.785"/>
      <mass value="0.6"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0006" iyz="0" izz="0.0005"/>
    </inertial>
  </link>
  <joint name="finger_left_joint" type="revolute">
    <parent link="gripper_base"/>
    <child link="finger_left"/>
    <origin xyz="0 0.02 0.06" rpy="0.2 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="5" lower="0" upper="0.8" velocity="1"/>
  </joint>
  <link name="finger_left">
    <inertial>
      <origin xyz="0 0 0.02"/>
      <mass value="0.05"/>
      <inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.000004"/>
    </inertial>
  </link>
  <joint name="finger_right_joint" type="revolute">
    <parent link="gripper_base"/>
    <child link="finger_right"/>
    <origin xyz="0 -0.02 0.06" rpy="-0.2 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit effort="5" lower="0" upper="0.8" velocity="1"/>
    <mimic joint="finger_left_joint"/>
  </joint>
  <link name="finger_right">
    <inertial>
      <origin xyz="0 0 0.02"/>
      <mass value="0.05"/>
      <inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.00001" iyz="0" izz="0.000004"/>
    </inertial>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="gripper_base"/>
    <child link="slider_link"/>
    <origin xyz="0.01 0 0.04"/>
    <axis xyz="0 0 1"/>
    <limit effort="20" lower="0" upper="0.03" velocity="0.1"/>
  </joint>
  <link name="slider_link">
    <inertial>
      <origin xyz="0 0 0.005"/>
      <mass value="0.08"/>
      <inertia ixx="0.000005" ixy="0" ixz="0" iyy="0.000005" iyz="0" izz="0.000003"/>
    </inertial>
  </link>
  <joint name="tcp_a" type="fixed">
    <parent link="gripper_base"/>
    <child link="tcp_mid"/>
    <origin xyz="0 0 0.08" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="tcp_mid"/>
  <joint name="tcp_b" type="fixed">
    <parent link="tcp_mid"/>
    <child link="tcp"/>
    <origin xyz="0.01 0.005 0.03" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>
</robot>
