<?xml version="1.0"?>
<!-- A GELLO leader for the xArm-7: the xArm-7 joint layout at an assumed half scale (not taken
     from the gello_mechanical CAD), so its joint angles are the follower's. Mass properties are
     an ESTIMATE, to be replaced by a measured or identified set before gravity compensation is
     enabled on a real leader:
     each link i carries the XL330-M288 of joint i+1 (18 g, ROBOTIS e-Manual) at the next joint's
     origin and its printed part (8 g hubs, 25 g upper arm and forearm) at the segment's midpoint;
     link7 carries the handle (10 g printed), the gripper servo (ID 8, 18 g) and the trigger
     (12 g), 3 cm out along the last axis.
     The base and link1 hold the first two servos; the base is fixed. Inertias: point masses
     plus a 1e-6 kg m^2 floor. Replace the whole file with a measured leader's URDF. -->
<robot name="gello_xarm7">
  <link name="link_base"/>
  <link name="link1">
    <inertial>
      <origin xyz="0.00000 0.00000 0.00000" rpy="0 0 0"/>
      <mass value="0.0260"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.00000 -0.10391 0.00000" rpy="0 0 0"/>
      <mass value="0.0430"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.02221 0.00000 0.00000" rpy="0 0 0"/>
      <mass value="0.0260"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0.02749 -0.12147 0.00000" rpy="0 0 0"/>
      <mass value="0.0430"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0.00000 0.00000 0.00000" rpy="0 0 0"/>
      <mass value="0.0260"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="link6">
    <inertial>
      <origin xyz="0.03215 0.04104 0.00000" rpy="0 0 0"/>
      <mass value="0.0260"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="link7">
    <inertial>
      <origin xyz="0.00000 0.00000 0.03000" rpy="0 0 0"/>
      <mass value="0.0400"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="link_base"/>
    <child link="link1"/>
    <origin xyz="0.00000 0.00000 0.13350" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="0.52" velocity="10.8"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.00000 0.00000 0.00000" rpy="-1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.05900" upper="2.09440" effort="0.52" velocity="10.8"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.00000 -0.14650 0.00000" rpy="1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="0.52" velocity="10.8"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.02625 0.00000 0.00000" rpy="1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.19198" upper="3.92700" effort="0.52" velocity="10.8"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.03875 -0.17125 0.00000" rpy="1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="0.52" velocity="10.8"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.00000 0.00000 0.00000" rpy="1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.69297" upper="3.14159" effort="0.52" velocity="10.8"/>
  </joint>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.03800 0.04850 0.00000" rpy="-1.5707963 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="0.52" velocity="10.8"/>
  </joint>
</robot>
