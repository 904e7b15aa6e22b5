<?xml version="1.0"?>
<!-- A non-xArm test arm: 6 movable joints (revolute, prismatic, continuous) with tilted and
     negative axes, fixed joints in the middle of the chain and a fixed side link (camera),
     full inertia tensors in rotated inertial frames. Used for the model reference checks. -->
<robot name="tilt6">
  <link name="base_link">
    <inertial>
      <origin xyz="0.01 -0.02 0.05" rpy="0.1 0 0.3"/>
      <mass value="2.5"/>
      <inertia ixx="0.0180267" ixy="-0.000152091" ixz="0.000353223" iyy="0.0184285" iyz="-0.000281593" izz="0.0179287"/>
    </inertial>
  </link>
  <link name="mount">
    <inertial>
      <origin xyz="0 0.01 0.02" rpy="0 0.2 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.00159379" ixy="0.000127709" ixz="-5.59985e-06" iyy="0.00178156" iyz="-1.8678e-05" izz="0.0015235"/>
    </inertial>
  </link>
  <link name="shoulder">
    <inertial>
      <origin xyz="0.003 0.02 0.08" rpy="0.3 -0.2 0.5"/>
      <mass value="1.8"/>
      <inertia ixx="0.00757981" ixy="-0.000175061" ixz="3.48713e-05" iyy="0.00780128" iyz="4.96613e-05" izz="0.00743689"/>
    </inertial>
  </link>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.15 0.01 -0.02" rpy="-0.4 0.1 0.2"/>
      <mass value="1.4"/>
      <inertia ixx="0.0101175" ixy="-0.000580471" ixz="-0.000532659" iyy="0.0106166" iyz="2.88411e-06" izz="0.00963282"/>
    </inertial>
  </link>
  <link name="upper_arm_cover">
    <inertial>
      <origin xyz="0.05 0 0.03" rpy="0.5 0.5 -0.5"/>
      <mass value="0.25"/>
      <inertia ixx="0.000712251" ixy="1.13034e-05" ixz="9.28637e-06" iyy="0.000744279" iyz="4.63882e-05" izz="0.000750181"/>
    </inertial>
  </link>
  <link name="slide">
    <inertial>
      <origin xyz="0.02 -0.01 0.1" rpy="0.2 -0.3 0.1"/>
      <mass value="0.9"/>
      <inertia ixx="0.00435256" ixy="-0.000180339" ixz="-3.60692e-05" iyy="0.00409783" iyz="0.000182908" izz="0.00416444"/>
    </inertial>
  </link>
  <link name="camera">
    <inertial>
      <origin xyz="0.01 0.02 0" rpy="0 0 1"/>
      <mass value="0.12"/>
      <inertia ixx="0.000305172" ixy="-1.92133e-05" ixz="-2.45938e-05" iyy="0.000294174" iyz="-5.67012e-06" izz="0.000313185"/>
    </inertial>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0.05 0.12" rpy="0.7 0.1 -0.2"/>
      <mass value="0.8"/>
      <inertia ixx="0.00430289" ixy="-0.000110404" ixz="5.90835e-05" iyy="0.00439649" iyz="0.000100234" izz="0.00429393"/>
    </inertial>
  </link>
  <link name="wrist1">
    <inertial>
      <origin xyz="0.01 0 0.03" rpy="-0.1 0.6 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.00162679" ixy="-7.59671e-06" ixz="9.8914e-05" iyy="0.00169415" iyz="-4.456e-06" izz="0.00167136"/>
    </inertial>
  </link>
  <link name="wrist1_adapter">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.000156105" ixy="7.73984e-07" ixz="1.19911e-05" iyy="0.000159435" iyz="3.11961e-06" izz="0.000147626"/>
    </inertial>
  </link>
  <link name="wrist2">
    <inertial>
      <origin xyz="0 0.02 0.01" rpy="0.25 0.25 0.25"/>
      <mass value="0.35"/>
      <inertia ixx="0.000851917" ixy="5.11883e-06" ixz="-2.67115e-06" iyy="0.000857007" iyz="-2.18124e-06" izz="0.000858878"/>
    </inertial>
  </link>
  <link name="tool0">
  </link>
  <joint name="mount_joint" type="fixed">
    <parent link="base_link"/>
    <child link="mount"/>
    <origin xyz="0.05 -0.03 0.12" rpy="0.02 -0.01 0.3"/>
  </joint>
  <joint name="j1_yaw" type="revolute">
    <parent link="mount"/>
    <child link="shoulder"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-3.1" upper="3.1" effort="80" velocity="2.5"/>
  </joint>
  <joint name="j2_tilted" type="revolute">
    <parent link="shoulder"/>
    <child link="upper_arm"/>
    <origin xyz="0.02 0.03 0.21" rpy="0.3 -0.2 0.1"/>
    <axis xyz="0.6 0.8 0.0"/>
    <limit lower="-2.0" upper="2.2" effort="120" velocity="2.0"/>
  </joint>
  <joint name="cover_joint" type="fixed">
    <parent link="upper_arm"/>
    <child link="upper_arm_cover"/>
    <origin xyz="0.1 0.0 0.04" rpy="1.2 0 -0.4"/>
  </joint>
  <joint name="j3_slide" type="prismatic">
    <parent link="upper_arm"/>
    <child link="slide"/>
    <origin xyz="0.32 0.01 -0.015" rpy="0 1.5708 0.2"/>
    <axis xyz="0.10045812911315204 -0.20091625822630407 0.9744438523975747"/>
    <limit lower="-0.05" upper="0.25" effort="300" velocity="0.4"/>
  </joint>
  <joint name="camera_joint" type="fixed">
    <parent link="slide"/>
    <child link="camera"/>
    <origin xyz="0.03 0.04 0.15" rpy="-0.5 0.2 1.1"/>
  </joint>
  <joint name="j4_roll" type="continuous">
    <parent link="slide"/>
    <child link="forearm"/>
    <origin xyz="0.0 -0.02 0.18" rpy="-0.7 0.3 0.0"/>
    <axis xyz="-0.2672612419124244 0.5345224838248488 0.8017837257372732"/>
    <limit effort="40" velocity="3.0"/>
  </joint>
  <joint name="j5_neg" type="revolute">
    <parent link="forearm"/>
    <child link="wrist1"/>
    <origin xyz="0.01 0.09 0.22" rpy="1.5708 0 0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="-2.5" upper="2.5" effort="25" velocity="3.5"/>
  </joint>
  <joint name="adapter_joint" type="fixed">
    <parent link="wrist1"/>
    <child link="wrist1_adapter"/>
    <origin xyz="0 0 0.045" rpy="0 0 0.7854"/>
  </joint>
  <joint name="j6_offset" type="revolute">
    <parent link="wrist1_adapter"/>
    <child link="wrist2"/>
    <origin xyz="0.015 -0.01 0.03" rpy="0.1 -0.4 0.25"/>
    <axis xyz="0.309426373877638 0.928279121632914 -0.20628424925175867"/>
    <limit lower="-3.0" upper="3.0" effort="15" velocity="4.0"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="wrist2"/>
    <child link="tool0"/>
    <origin xyz="0.0 0.0 0.07" rpy="3.14159 0 0"/>
  </joint>
</robot>
