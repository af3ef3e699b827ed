<?xml version="1.0"?>
<robot name="kiro">
  <link name="base_link"/>
  <link name="link_1">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="60"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1.2"/>
    </inertial>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 -0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.523598776" upper="0.523598776" effort="1e6" velocity="10"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.3825 0 0" rpy="0 0 0"/>
      <mass value="45"/>
      <inertia ixx="0.144" ixy="0" ixz="0" iyy="2.19" iyz="0" izz="2.19"/>
    </inertial>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.2 0 0" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.30899694" upper="-0.0872664626" effort="1e6" velocity="10"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0.291 0 0" rpy="0 0 0"/>
      <mass value="30"/>
      <inertia ixx="0.08" ixy="0" ixz="0" iyy="0.85" iyz="0" izz="0.85"/>
    </inertial>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.765 -0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="2.18166156" effort="1e6" velocity="10"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0.17 0 0" rpy="0 0 0"/>
      <mass value="15"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.145" iyz="0" izz="0.145"/>
    </inertial>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0.582 -0 0" rpy="0 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.22173048" upper="0.436332313" effort="1e6" velocity="10"/>
  </joint>
  <link name="link_5">
    <inertial>
      <origin xyz="0 -0.2 0" rpy="0 0 0"/>
      <mass value="10"/>
      <inertia ixx="0.133" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.133"/>
    </inertial>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.34 -0 0" rpy="1.57079632679 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="1.04719755" upper="2.0943951" effort="1e6" velocity="10"/>
  </joint>
  <link name="link_6">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.06" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0 -0.4 2.4492936e-17" rpy="1.57079632679 -0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.44346095" upper="2.44346095" effort="1e6" velocity="10"/>
  </joint>
  <link name="tool0"/>
  <joint name="tool_joint" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>
</robot>
