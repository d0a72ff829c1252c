<?xml version="1.0"?>
<!--
  Manutec r2, six-axis anthropomorphic arm with a spherical wrist, for joint-space motion planning.

  No r2 data has been found. Every number below is tagged with its source:
    [r3-DFVLR] Otter & Tuerk, DFVLR model 2 of the Manutec r3 (R3M2SI routine).
    [r3-MA]    Otter, ModelicaAdditions r3 model (2000), original DLR geometry and animation shapes.
    [r3-MSL]   Modelica Standard Library RobotR3 example (reference-path settings; its link lengths are NOT used).
    [EST]      estimate; the basis is given next to the number.
  Source and derivations: shared robot datasheet "manutec_r2_datasheet.md", sections 1-3.
  Measure shoulder height, link lengths, wrist ranges and link envelopes on a real r2 before use.

  Conventions: z up; at q = 0 every link points straight up along +z (the "candle" pose).
  Link frames sit on their joint axes and are parallel to base_link at q = 0.
  Joint axes: 1 vertical (z), 2 and 3 horizontal and parallel (y), 4 forearm roll (z), 5 wrist pitch (y), 6 flange roll (z).
  Modelica frame (x, y up, z) -> URDF (y, z, x): axes r1 = y_M, r2 = x_M, r3 = x_M, r4 = y_M, r5 = x_M, r6 = y_M [r3-MA].
  Sign conventions are the DLR models', not necessarily the Manutec controller's.
  Flange height at q = 0: 0.40 + 0.50 + 0.73 + 0.15 = 1.78 m.
  Collision shapes are the r3 animation primitives [r3-MA], schematic and thin: plan with a safety margin.
  The floor is not part of the robot; scenes add it.
-->
<robot name="manutec_r2">

  <link name="base_link">
    <!-- base column cylinder b0: radius 0.15, length 0.225, from the mounting plane up [r3-MA b0] -->
    <collision>
      <origin xyz="0 0 0.1125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.15" length="0.225"/></geometry>
    </collision>
  </link>

  <link name="link_1">
    <!-- turret box b1: 0.20 x 0.15 x 0.25, centre 0.35 above the mounting plane,
         i.e. from 0.175 below to 0.075 above the shoulder axis [r3-MA b1] -->
    <collision>
      <origin xyz="0 0 0.35" rpy="0 0 0"/>
      <geometry><box size="0.20 0.15 0.25"/></geometry>
    </collision>
    <!-- no inertial: link_1 mass is not given (not in DFVLR model 2); only izz about axis 1 = 1.16 kg m^2 is known [r3-DFVLR] -->
  </link>

  <link name="link_2">
    <!-- upper arm b2 "beam": 0.20 x 0.15 x 0.50, offset 0.15 sideways along axis 2 (x_M -> y_U) [r3-MA b2] -->
    <collision>
      <origin xyz="0 0.15 0.25" rpy="0 0 0"/>
      <geometry><box size="0.20 0.15 0.50"/></geometry>
    </collision>
    <!-- mass 56.5 kg [r3-DFVLR]; CoM (0, 0.172, 0.205) = 0.172 along axis 2, 0.205 along the arm [r3-DFVLR];
         inertia about CoM ixx 2.73, iyy 2.58, izz 0.64, iyz -0.46 kg m^2 [r3-MA b2, DLR measurement, Tuerk 1990] -->
    <inertial>
      <origin xyz="0 0.172 0.205" rpy="0 0 0"/>
      <mass value="56.5"/>
      <inertia ixx="2.73" ixy="0" ixz="0" iyy="2.58" iyz="-0.46" izz="0.64"/>
    </inertial>
  </link>

  <link name="link_3">
    <!-- elbow housing b3: cube 0.15, centred on the elbow axis [r3-MA b3] -->
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.15 0.15 0.15"/></geometry>
    </collision>
    <!-- mass 26.4 kg; CoM (0, 0.064, -0.034); inertia about CoM ixx 0.413, iyy 0.279, izz 0.245, iyz -0.070 kg m^2 [r3-MA b3] -->
    <inertial>
      <origin xyz="0 0.064 -0.034" rpy="0 0 0"/>
      <mass value="26.4"/>
      <inertia ixx="0.413" ixy="0" ixz="0" iyy="0.279" iyz="-0.070" izz="0.245"/>
    </inertial>
  </link>

  <link name="link_4">
    <!-- forearm b4: cylinder radius 0.05, length 0.73, centre 0.44 above the elbow (spans 0.075 ... 0.805) [r3-MA b4] -->
    <collision>
      <origin xyz="0 0 0.44" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.73"/></geometry>
    </collision>
    <!-- mass 28.7 kg; CoM (0, 0, 0.32); inertia about CoM ixx 1.67, iyy 1.67, izz 0.081 kg m^2 [r3-MA b4] -->
    <inertial>
      <origin xyz="0 0 0.32" rpy="0 0 0"/>
      <mass value="28.7"/>
      <inertia ixx="1.67" ixy="0" ixz="0" iyy="1.67" iyz="0" izz="0.081"/>
    </inertial>
  </link>

  <link name="link_5">
    <!-- wrist b5: box 0.10 x 0.075 x 0.225, centre 0.0375 above the wrist centre (spans -0.075 ... 0.15) [r3-MA b5] -->
    <collision>
      <origin xyz="0 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.10 0.075 0.225"/></geometry>
    </collision>
    <!-- mass 5.2 kg; CoM (0, 0, 0.023); inertia about CoM ixx 1.53, iyy 1.25, izz 0.81 kg m^2 [r3-MA b5],
         kept as published although very large for 5.2 kg -->
    <inertial>
      <origin xyz="0 0 0.023" rpy="0 0 0"/>
      <mass value="5.2"/>
      <inertia ixx="1.53" ixy="0" ixz="0" iyy="1.25" iyz="0" izz="0.81"/>
    </inertial>
  </link>

  <link name="link_6">
    <!-- test load box: 0.05 x 0.05 x 0.125 from the flange face (0.15) to 0.275 above the wrist centre [r3-MA load];
         it stands in for a small tool so that reaching motions keep it clear. No inertial: the load is 0 ... 15 kg [r3-DFVLR]. -->
    <collision>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.125"/></geometry>
    </collision>
  </link>

  <link name="flange"/>
  <link name="load_point"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <!-- axis 1 vertical through the base centre; no horizontal offset to axis 2 [r3-MA b1 r = 0] -->
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-2.97 rad (+-170 deg) limit switches, 3.0 rad/s, 945 N m (7.5 V x 126 N m/V) [r3-DFVLR] -->
    <limit lower="-2.97" upper="2.97" velocity="3.0" effort="945"/>
  </joint>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <!-- shoulder height 0.40 [EST: ModelicaAdditions animation, base body starts 0.40 below the shoulder, r0 = {0,-0.4,0}] -->
    <origin xyz="0 0 0.40" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- +-2.01 rad (+-115 deg), 1.5 rad/s, 1890 N m (7.5 V x 252 N m/V) [r3-DFVLR] -->
    <limit lower="-2.01" upper="2.01" velocity="1.5" effort="1890"/>
  </joint>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <!-- upper arm length 0.50 [r3-DFVLR "length of arm 2", r3-MA b2 r = {0,0.5,0}] -->
    <origin xyz="0 0 0.50" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- +-2.86 rad (+-164 deg), 5.2 rad/s, 540 N m (7.5 V x 72 N m/V) [r3-DFVLR] -->
    <limit lower="-2.86" upper="2.86" velocity="5.2" effort="540"/>
  </joint>

  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <!-- forearm axis passes through the elbow axis [r3-MA b3 r = 0] -->
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-2.97 rad [EST: by analogy with joint 1, no r3 source]; 3.1 rad/s [r3-MSL refSpeedMax, below 315/99 = 3.18 motor bound];
         180 N m [EST: MSL motor constant x 9 A x gear ratio x 0.861 DFVLR calibration factor] -->
    <limit lower="-2.97" upper="2.97" velocity="3.1" effort="180"/>
  </joint>

  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <!-- elbow to wrist centre 0.73 [r3-MA b4 r = {0,0.73,0}] -->
    <origin xyz="0 0 0.73" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- +-1.92 rad (+-110 deg) [EST: range commanded by the MSL FullRobot demo]; 3.1 rad/s [r3-MSL refSpeedMax];
         160 N m [EST: as joint 4] -->
    <limit lower="-1.92" upper="1.92" velocity="3.1" effort="160"/>
  </joint>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <!-- axes 4, 5, 6 meet at the wrist centre [r3-MA b5 r = 0] -->
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-2.97 rad [EST: by analogy with joint 1]; 3.1 rad/s [EST: min of MSL refSpeedMax 4.1 and 315/99 = 3.18];
         65 N m [EST: as joint 4] -->
    <limit lower="-2.97" upper="2.97" velocity="3.1" effort="65"/>
  </joint>

  <joint name="flange_fixed" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <!-- flange face 0.15 above the wrist centre [EST: start of the MA test load box, r0 = {0,0.15,0}] -->
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>

  <joint name="load_point_fixed" type="fixed">
    <parent link="link_6"/>
    <child link="load_point"/>
    <!-- DFVLR load point 0.25 above the wrist centre: 0.98 m from axis 3 minus 0.73 [r3-DFVLR] -->
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
  </joint>

</robot>
