<?xml version="1.0"?>
<!-- A UR5e-class 6-DoF arm with a suction tool, written for BehAct from the arm's published
     DH parameters and link masses. Joint i sits at Tx(a[i-1]) Rx(alpha[i-1]) Tz(d[i]) of the
     previous link frame and turns about its z axis, so link frames are the DH frames.
     Collision shapes are coarse cylinders used by the planner and the simulator. -->
<robot name="ur5e_suction">
  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.04"/><mass value="4.0"/><inertia ixx="0.0061" ixy="0" ixz="0" iyy="0.0061" iyz="0" izz="0.0113"/></inertial>
    <visual><origin xyz="0 0 0.045"/><geometry><cylinder radius="0.075" length="0.09"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.045"/><geometry><cylinder radius="0.075" length="0.09"/></geometry></collision>
  </link>
  <link name="shoulder_link">
    <inertial><origin xyz="0 0 0"/><mass value="3.761"/><inertia ixx="0.0104368" ixy="0" ixz="0" iyy="0.0104368" iyz="0" izz="0.0067698"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.15"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.15"/></geometry></collision>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853072" upper="6.2831853072" effort="150" velocity="3.1415926536"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="upper_arm_link">
    <inertial><origin xyz="-0.2125 0 0"/><mass value="8.058"/><inertia ixx="0.0121877" ixy="0" ixz="0" iyy="0.198294" iyz="0" izz="0.198294"/></inertial>
    <visual><origin xyz="-0.2125 0 0" rpy="0 1.5707963268 0"/><geometry><cylinder radius="0.055" length="0.535"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="-0.2125 0 0" rpy="0 1.5707963268 0"/><geometry><cylinder radius="0.055" length="0.535"/></geometry></collision>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853072" upper="6.2831853072" effort="150" velocity="3.1415926536"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="forearm_link">
    <inertial><origin xyz="-0.196 0 0"/><mass value="2.846"/><inertia ixx="0.00288157" ixy="0" ixz="0" iyy="0.056586" iyz="0" izz="0.056586"/></inertial>
    <visual><origin xyz="-0.196 0 0" rpy="0 1.5707963268 0"/><geometry><cylinder radius="0.045" length="0.4822"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="-0.196 0 0" rpy="0 1.5707963268 0"/><geometry><cylinder radius="0.045" length="0.4822"/></geometry></collision>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.1415926536" effort="150" velocity="3.1415926536"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="wrist_1_link">
    <inertial><origin xyz="0 0 0"/><mass value="1.37"/><inertia ixx="0.00207498" ixy="0" ixz="0" iyy="0.00207498" iyz="0" izz="0.00138713"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.11"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.11"/></geometry></collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853072" upper="6.2831853072" effort="28" velocity="3.1415926536"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="wrist_2_link">
    <inertial><origin xyz="0 0 0"/><mass value="1.3"/><inertia ixx="0.00196896" ixy="0" ixz="0" iyy="0.00196896" iyz="0" izz="0.00131625"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.11"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.11"/></geometry></collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.5707963268 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853072" upper="6.2831853072" effort="28" velocity="3.1415926536"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="wrist_3_link">
    <inertial><origin xyz="0 0 -0.01"/><mass value="0.365"/><inertia ixx="0.000233448" ixy="0" ixz="0" iyy="0.000233448" iyz="0" izz="0.000369562"/></inertial>
    <visual><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.04"/></geometry><material name="blue"/></visual>
    <collision><origin xyz="0 0 -0.01" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.04"/></geometry></collision>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="-1.5707963268 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2831853072" upper="6.2831853072" effort="28" velocity="3.1415926536"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="suction_tool">
    <inertial><origin xyz="0 0 0.06"/><mass value="0.25"/><inertia ixx="0.00031" ixy="0" ixz="0" iyy="0.00031" iyz="0" izz="0.00003"/></inertial>
    <visual><origin xyz="0 0 0.055"/><geometry><cylinder radius="0.015" length="0.11"/></geometry><material name="black"/></visual>
    <collision><origin xyz="0 0 0.055"/><geometry><cylinder radius="0.02" length="0.11"/></geometry></collision>
  </link>
  <joint name="tool_mount" type="fixed"><parent link="wrist_3_link"/><child link="suction_tool"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>
  <!-- The tool centre point: the suction cup's lip, z pointing out of the cup. -->
  <link name="tool_tip"/>
  <joint name="tool_tip_joint" type="fixed"><parent link="suction_tool"/><child link="tool_tip"/><origin xyz="0 0 0.12" rpy="0 0 0"/></joint>
</robot>
