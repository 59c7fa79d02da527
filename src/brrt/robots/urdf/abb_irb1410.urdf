<?xml version="1.0"?>
<!--
  ABB IRB 1410 (5 kg payload, 1.44 m reach), approximated with primitive shapes for brrt.

  Kinematics follow the ROS-Industrial ABB convention (as in abb_irb2400 / abb_irb4600): every joint frame is
  aligned with base_link at the zero configuration, x forward, z up; joint_2/3/5 turn about +y (positive tilts
  the upper arm forward / the forearm down / the flange down), joint_1 about +z, joint_4/6 about +x; link_6's
  origin is the flange centre and tool0 is link_6 turned by +90 deg about y, so tool0's z axis points out of the
  flange (horizontally forward along base +x at q = 0).

  Dimensions (ABB IRB 1410 product specification, "Dimensions" / "Working range" figures):
    floor -> axis 2            0.475 m   (joint_2 z)
    axis 1 -> axis 2 offset    0.150 m   (joint_2 x)
    axis 2 -> axis 3 (upper)   0.600 m   (joint_3 z)
    axis 3 -> axis 4 offset    0.120 m   (joint_4 z)
    axis 3 -> wrist centre     0.720 m   (joint_5 x, measured along the forearm)
    wrist centre -> flange     0.085 m   (joint_6 x)
  Check: the documented 1.44 m reach is the wrist centre's largest horizontal distance from axis 1,
  0.150 + 0.600 sin(70 deg) + hypot(0.720, 0.120) = 0.150 + 0.564 + 0.730 = 1.444 m.

  Joint ranges and maximum speeds (same product specification, "Axis / Range / Max speed" table):
    axis 1  +170 .. -170 deg   120 deg/s  (2.0944 rad/s)
    axis 2   +70 ..  -70 deg   120 deg/s
    axis 3   +70 ..  -65 deg   120 deg/s
    axis 4  +150 .. -150 deg   280 deg/s  (4.8869 rad/s)
    axis 5  +115 .. -115 deg   280 deg/s
    axis 6  +300 .. -300 deg   280 deg/s
  The real arm couples axes 2 and 3 through its parallel linkage (the allowed axis 3 range depends on axis 2);
  that coupling is not modelled here. Efforts are nominal placeholders (brrt never uses them).

  Collision and visual geometry are the same boxes and cylinders (cylinders along the local z axis, as URDF
  defines them), sized to the published outline drawings to within a few centimetres.
-->
<robot name="abb_irb1410">
  <material name="abb_orange"><color rgba="1.0 0.43 0.0 1.0"/></material>
  <material name="abb_grey"><color rgba="0.35 0.35 0.35 1.0"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.19" length="0.2"/></geometry>
      <material name="abb_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.19" length="0.2"/></geometry>
    </collision>
  </link>

  <link name="link_1">
    <visual>
      <origin xyz="0.05 0 0.33" rpy="0 0 0"/>
      <geometry><box size="0.34 0.28 0.28"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0.05 0 0.33" rpy="0 0 0"/>
      <geometry><box size="0.34 0.28 0.28"/></geometry>
    </collision>
  </link>

  <link name="link_2">
    <visual>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><box size="0.14 0.14 0.74"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><box size="0.14 0.14 0.74"/></geometry>
    </collision>
  </link>

  <link name="link_3">
    <visual>
      <origin xyz="-0.05 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.3 0.16 0.2"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="-0.05 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.3 0.16 0.2"/></geometry>
    </collision>
  </link>

  <link name="link_4">
    <visual>
      <origin xyz="0.36 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.06" length="0.52"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0.36 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.06" length="0.52"/></geometry>
    </collision>
  </link>

  <link name="link_5">
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.12"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <visual>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.12"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
    </collision>
  </link>

  <link name="link_6">
    <visual>
      <origin xyz="-0.0075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.0315" length="0.015"/></geometry>
      <material name="abb_grey"/>
    </visual>
    <collision>
      <origin xyz="-0.0075 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.0315" length="0.015"/></geometry>
    </collision>
  </link>

  <link name="tool0"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="1000" velocity="2.0943951023931953"/>
  </joint>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.15 0 0.475" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2217304763960306" upper="1.2217304763960306" effort="1000" velocity="2.0943951023931953"/>
  </joint>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.6" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.1344640137963142" upper="1.2217304763960306" effort="1000" velocity="2.0943951023931953"/>
  </joint>

  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.6179938779914944" upper="2.6179938779914944" effort="500" velocity="4.886921905584122"/>
  </joint>

  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.72 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.007128639793479" upper="2.007128639793479" effort="500" velocity="4.886921905584122"/>
  </joint>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.085 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-5.235987755982989" upper="5.235987755982989" effort="500" velocity="4.886921905584122"/>
  </joint>

  <joint name="link_6-tool0" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
