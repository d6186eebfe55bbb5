<?xml version="1.0"?>
<!-- A UR5-like arm with a suction tool, made by gem_lite from primitive shapes only.
     Kinematics follow the public UR5 DH parameters (d1 0.0892, d4 0.109, d5 0.0947, d6 0.0823),
     as the CLIPort benchmark's arm, except that the upper arm and forearm are 15 % longer
     (0.49 and 0.45 m instead of 0.425 and 0.392): with the true lengths the far workspace corners
     (0.75, +-0.5) are out of reach, so objects spawned there could never be picked. The arm links are visual only (no
     collision geometry), so the arm cannot knock objects over; only the suction tip collides,
     which is what the pick-and-place primitive senses. The world->base joint turns the arm by pi
     about z, as in the benchmark, so that the home configuration reaches into +x. -->
<robot name="ur5_suction">
  <material name="arm_grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <material name="joint_blue"><color rgba="0.25 0.4 0.6 1"/></material>
  <material name="tool_dark"><color rgba="0.15 0.15 0.15 1"/></material>

  <link name="world"/>
  <joint name="world_joint" type="fixed">
    <parent link="world"/><child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>

  <link name="base_link">
    <inertial><mass value="4.0"/><origin xyz="0 0 0.04"/><inertia ixx="0.0044" iyy="0.0044" izz="0.0072" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.04"/><geometry><cylinder radius="0.075" length="0.08"/></geometry><material name="joint_blue"/></visual>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.15"/>
  </joint>
  <link name="shoulder_link">
    <inertial><mass value="3.7"/><inertia ixx="0.0103" iyy="0.0103" izz="0.0067" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.06 0" rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.15"/></geometry><material name="joint_blue"/></visual>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.5707963 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.15"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><mass value="8.4"/><origin xyz="0 0 0.28"/><inertia ixx="0.23" iyy="0.23" izz="0.015" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.245"/><geometry><cylinder radius="0.05" length="0.49"/></geometry><material name="arm_grey"/></visual>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.49" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" effort="150" velocity="3.15"/>
  </joint>
  <link name="forearm_link">
    <inertial><mass value="2.3"/><origin xyz="0 0 0.25"/><inertia ixx="0.03" iyy="0.03" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.225"/><geometry><cylinder radius="0.04" length="0.45"/></geometry><material name="arm_grey"/></visual>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="0 0 0.45" rpy="0 1.5707963 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_1_link">
    <inertial><mass value="1.2"/><inertia ixx="0.0026" iyy="0.0026" izz="0.0026" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.09 0" rpy="1.5707963 0 0"/><geometry><cylinder radius="0.04" length="0.1"/></geometry><material name="joint_blue"/></visual>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_2_link">
    <inertial><mass value="1.2"/><inertia ixx="0.0026" iyy="0.0026" izz="0.0026" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.09"/><geometry><cylinder radius="0.04" length="0.1"/></geometry><material name="joint_blue"/></visual>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_3_link">
    <inertial><mass value="0.19"/><inertia ixx="0.0002" iyy="0.0002" izz="0.0002" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.07 0" rpy="1.5707963 0 0"/><geometry><cylinder radius="0.035" length="0.03"/></geometry><material name="arm_grey"/></visual>
  </link>

  <!-- tool0: the flange, z axis along the tool (pointing away from the wrist). -->
  <joint name="tool0_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="tool0"/>
    <origin xyz="0 0.0823 0" rpy="-1.5707963 0 0"/>
  </joint>
  <link name="tool0">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.03"/><geometry><cylinder radius="0.02" length="0.06"/></geometry><material name="tool_dark"/></visual>
    <visual><origin xyz="0 0 0.08"/><geometry><cylinder radius="0.006" length="0.05"/></geometry><material name="tool_dark"/></visual>
  </link>

  <!-- The suction tip, 0.12 m beyond tool0 as in the benchmark: the only link that collides. -->
  <joint name="tool_tip_joint" type="fixed">
    <parent link="tool0"/><child link="tool_tip"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
  <link name="tool_tip">
    <inertial><mass value="0.01"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.007"/><geometry><cylinder radius="0.008" length="0.014"/></geometry><material name="tool_dark"/></visual>
    <collision><origin xyz="0 0 -0.007"/><geometry><cylinder radius="0.004" length="0.014"/></geometry></collision>
  </link>
</robot>
