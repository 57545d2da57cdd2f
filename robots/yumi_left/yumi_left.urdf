<?xml version="1.0"?>
<!--
  ABB IRB 14000 (YuMi), left arm, written for this project from the published kinematic
  figures (joint frames, axes, limits) collected in shared/notes/yumi-left-arm.md.
  Every joint axis is the local z axis of its child link. Chain order: joint_1_l,
  joint_2_l, joint_7_l (ABB's axis 7, the arm angle, is the third joint), joint_3_l,
  joint_4_l, joint_5_l, joint_6_l, then the fixed flange frame gripper_l_base.

  Geometry is our own and simple: each link is one cylinder from its joint origin to the
  next joint origin (collision and visual), with radii of the arm's size (0.05 m at the
  shoulder down to 0.03 m at the flange); the body is two boxes. No meshes, no gripper
  fingers. Masses and inertias are omitted: the controller is kinematic.

  Acceleration limits (not published by ABB; chosen here, see README.md beside this
  file). The `acceleration` attribute of <limit> is not part of the URDF standard; other
  parsers ignore it, robots.loader reads it. Values, rad/s^2:

    joint_1_l: 6
    joint_2_l: 6
    joint_7_l: 6
    joint_3_l: 6
    joint_4_l: 4
    joint_5_l: 4
    joint_6_l: 4
  They keep the commanded part of the flange acceleration, |J(q) qdd|, at or below the
  product's 11 m/s^2 over the whole joint range (worst case over sampled configurations
  with sum_i |J_i(q)| a_max_i): see README.md for the figures.
-->
<robot name="yumi_left">
  <material name="yumi_light"><color rgba="0.86 0.86 0.86 1"/></material>
  <material name="yumi_dark"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="yumi_flange"><color rgba="0.75 0.6 0.2 1"/></material>

  <link name="base"/>
  <joint name="base_to_body" type="fixed">
    <parent link="base"/>
    <child link="body"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Body: base plate on the table (z = 0 is the table top) and torso. Static. -->
  <link name="body">
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.40 0.50 0.10"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <visual>
      <origin xyz="-0.06 0 0.30" rpy="0 0 0"/>
      <geometry><box size="0.20 0.20 0.40"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.40 0.50 0.10"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.06 0 0.30" rpy="0 0 0"/>
      <geometry><box size="0.20 0.20 0.40"/></geometry>
    </collision>
  </link>

  <!-- joint_1_l: ABB range +-168.5 deg -->
  <joint name="joint_1_l" type="revolute">
    <parent link="body"/>
    <child link="link_1_l"/>
    <origin xyz="0.05355 0.07250 0.41492" rpy="0.9781 -0.5716 2.3180"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.94088" upper="2.94088" velocity="3.1416" effort="30" acceleration="6"/>
  </joint>
  <link name="link_1_l">
    <visual>
      <origin xyz="0.015 0 0.05" rpy="0 0.291457 0"/>
      <geometry><cylinder radius="0.05" length="0.10440"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.040"/></geometry>
      <material name="yumi_dark"/>
    </visual>
    <collision>
      <origin xyz="0.015 0 0.05" rpy="0 0.291457 0"/>
      <geometry><cylinder radius="0.05" length="0.10440"/></geometry>
    </collision>
  </link>

  <!-- joint_2_l: ABB range -143.5 .. +43.5 deg -->
  <joint name="joint_2_l" type="revolute">
    <parent link="link_1_l"/>
    <child link="link_2_l"/>
    <origin xyz="0.03 0 0.1" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.50455" upper="0.75922" velocity="3.1416" effort="30" acceleration="6"/>
  </joint>
  <link name="link_2_l">
    <visual>
      <origin xyz="-0.015 0.086415 0" rpy="-1.570796 -0.171868 0.171868"/>
      <geometry><cylinder radius="0.05" length="0.17541"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.040"/></geometry>
      <material name="yumi_dark"/>
    </visual>
    <collision>
      <origin xyz="-0.015 0.086415 0" rpy="-1.570796 -0.171868 0.171868"/>
      <geometry><cylinder radius="0.05" length="0.17541"/></geometry>
    </collision>
  </link>

  <!-- joint_7_l: ABB range +-168.5 deg -->
  <joint name="joint_7_l" type="revolute">
    <parent link="link_2_l"/>
    <child link="link_3_l"/>
    <origin xyz="-0.03 0.17283 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.94088" upper="2.94088" velocity="3.1416" effort="30" acceleration="6"/>
  </joint>
  <link name="link_3_l">
    <visual>
      <origin xyz="-0.02094 0 0.039365" rpy="0 -0.488876 0"/>
      <geometry><cylinder radius="0.045" length="0.08918"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.036"/></geometry>
      <material name="yumi_dark"/>
    </visual>
    <collision>
      <origin xyz="-0.02094 0 0.039365" rpy="0 -0.488876 0"/>
      <geometry><cylinder radius="0.045" length="0.08918"/></geometry>
    </collision>
  </link>

  <!-- joint_3_l: ABB range -123.5 .. +80 deg -->
  <joint name="joint_3_l" type="revolute">
    <parent link="link_3_l"/>
    <child link="link_4_l"/>
    <origin xyz="-0.04188 0 0.07873" rpy="1.5707963267948966 -1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.15548" upper="1.39626" velocity="3.1416" effort="30" acceleration="6"/>
  </joint>
  <link name="link_4_l">
    <visual>
      <origin xyz="0.02025 0.082305 0" rpy="-1.570796 0.241244 -0.241244"/>
      <geometry><cylinder radius="0.045" length="0.16952"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.036"/></geometry>
      <material name="yumi_dark"/>
    </visual>
    <collision>
      <origin xyz="0.02025 0.082305 0" rpy="-1.570796 0.241244 -0.241244"/>
      <geometry><cylinder radius="0.045" length="0.16952"/></geometry>
    </collision>
  </link>

  <!-- joint_4_l: ABB range +-290 deg -->
  <joint name="joint_4_l" type="revolute">
    <parent link="link_4_l"/>
    <child link="link_5_l"/>
    <origin xyz="0.0405 0.16461 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-5.06145" upper="5.06145" velocity="6.9813" effort="30" acceleration="4"/>
  </joint>
  <link name="link_5_l">
    <visual>
      <origin xyz="-0.0135 0 0.050195" rpy="0 -0.262734 0"/>
      <geometry><cylinder radius="0.04" length="0.10396"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.032"/></geometry>
      <material name="yumi_dark"/>
    </visual>
    <collision>
      <origin xyz="-0.0135 0 0.050195" rpy="0 -0.262734 0"/>
      <geometry><cylinder radius="0.04" length="0.10396"/></geometry>
    </collision>
  </link>

  <!-- joint_5_l: ABB range -88 .. +138 deg -->
  <joint name="joint_5_l" type="revolute">
    <parent link="link_5_l"/>
    <child link="link_6_l"/>
    <origin xyz="-0.027 0 0.10039" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.53589" upper="2.40855" velocity="6.9813" effort="30" acceleration="4"/>
  </joint>
  <link name="link_6_l">
    <visual>
      <origin xyz="0.0135 0.0145 0" rpy="-1.570796 0.749699 -0.749699"/>
      <geometry><cylinder radius="0.035" length="0.03962"/></geometry>
      <material name="yumi_light"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.028"/></geometry>
      <material name="yumi_dark"/>
    </visual>
    <collision>
      <origin xyz="0.0135 0.0145 0" rpy="-1.570796 0.749699 -0.749699"/>
      <geometry><cylinder radius="0.035" length="0.03962"/></geometry>
    </collision>
  </link>

  <!-- joint_6_l: ABB range +-229 deg -->
  <joint name="joint_6_l" type="revolute">
    <parent link="link_6_l"/>
    <child link="link_7_l"/>
    <origin xyz="0.027 0.029 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.9968" upper="3.9968" velocity="6.9813" effort="30" acceleration="4"/>
  </joint>
  <link name="link_7_l">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.01400"/></geometry>
      <material name="yumi_flange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.024"/></geometry>
      <material name="yumi_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.01400"/></geometry>
    </collision>
  </link>

  <!-- Flange: where the gripper mounts; the end-effector frame of the controller. -->
  <joint name="gripper_l_joint" type="fixed">
    <parent link="link_7_l"/>
    <child link="gripper_l_base"/>
    <origin xyz="0 0 0.007" rpy="0 0 3.141592653589793"/>
  </joint>
  <link name="gripper_l_base"/>
</robot>
