<?xml version="1.0"?>
<!-- A 7-DoF example arm as public robot descriptions write it: STL meshes behind package:// URIs, a
     two-finger gripper whose right finger mimics the left, and tags Drake does not read. -->
<robot name="seven_dof_arm">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="link1">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="link3">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="link4">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="link5">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="link6">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="link7">
    <inertial><origin xyz="0 0 0.15"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.15"/><geometry><mesh filename="package://seven_dof_arm/meshes/link.stl"/></geometry></collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/><child link="link1"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/><safety_controller soft_lower_limit="-2.7" soft_upper_limit="2.7" k_position="10" k_velocity="1"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/><child link="link2"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/><safety_controller soft_lower_limit="-2.7" soft_upper_limit="2.7" k_position="10" k_velocity="1"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/><child link="link3"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/><safety_controller soft_lower_limit="-2.7" soft_upper_limit="2.7" k_position="10" k_velocity="1"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/><child link="link4"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/><safety_controller soft_lower_limit="-2.7" soft_upper_limit="2.7" k_position="10" k_velocity="1"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/><child link="link5"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/><safety_controller soft_lower_limit="-2.7" soft_upper_limit="2.7" k_position="10" k_velocity="1"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/><child link="link6"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/><safety_controller soft_lower_limit="-2.7" soft_upper_limit="2.7" k_position="10" k_velocity="1"/>
  </joint>
  <joint name="joint7" type="revolute">
    <parent link="link6"/><child link="link7"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="10" velocity="2"/><safety_controller soft_lower_limit="-2.7" soft_upper_limit="2.7" k_position="10" k_velocity="1"/>
  </joint>
  <link name="finger_left">
    <inertial><origin xyz="0 0 0.025"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.025"/><geometry><mesh filename="package://seven_dof_arm/meshes/finger.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.025"/><geometry><mesh filename="package://seven_dof_arm/meshes/finger.stl"/></geometry></collision>
  </link>
  <link name="finger_right">
    <inertial><origin xyz="0 0 0.025"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.025"/><geometry><mesh filename="package://seven_dof_arm/meshes/finger.stl"/></geometry></visual>
    <collision><origin xyz="0 0 0.025"/><geometry><mesh filename="package://seven_dof_arm/meshes/finger.stl"/></geometry></collision>
  </link>
  <joint name="finger_left_joint" type="prismatic">
    <parent link="link7"/><child link="finger_left"/><origin xyz="0 0.02 0.3"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
  </joint>
  <joint name="finger_right_joint" type="prismatic">
    <parent link="link7"/><child link="finger_right"/><origin xyz="0 -0.02 0.3"/><axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/><mimic joint="finger_left_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="hand"/>
  <joint name="hand_joint" type="fixed"><parent link="link7"/><child link="hand"/><origin xyz="0 0 0.35"/></joint>
  <transmission name="joint1_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint1_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
</robot>
