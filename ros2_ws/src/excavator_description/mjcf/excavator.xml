<!--
  A 20-tonne-class hydraulic excavator (backhoe), patterned on the CAT 320 and the Hitachi ZX200.
  This file is the one model of the machine: the simulator runs it (through scene.xml) and the
  kinematics/IK load it with pinocchio.buildModelFromMJCF. Figures and their sources are in
  ../README.md. Units: SI (m, kg, N, N*m, s), angles in radians (comments give degrees).

  Frames (REP-103, x forward, y left, z up). Every body frame is aligned with its parent at the
  zero joint configuration, and boom, stick and bucket share the pitch axis +y, so the bucket's
  absolute pitch in base_link is q = boom_joint + stick_joint + bucket_joint.
  Positive pitch rotates x towards -z: a positive boom angle lowers the boom, a positive stick
  angle folds the stick in under the boom, a positive bucket angle curls the bucket.
-->
<mujoco model="excavator">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="machine">
      <geom contype="1" conaffinity="1" friction="0.8 0.01 0.001" rgba="0.93 0.72 0.10 1"/>
      <joint damping="0" armature="0"/>
    </default>
    <default class="sensor">
      <site size="0.06" rgba="0.1 0.1 0.9 1" group="3"/>
    </default>
  </default>

  <custom>
    <!-- Joint speed limits [rad/s], enforced by the simulator as the hydraulic flow limit and
         used by the planner and controller. Swing 68 deg/s is the upper end of the class. -->
    <numeric name="velocity_limit:swing_joint" data="1.187"/>
    <numeric name="velocity_limit:boom_joint" data="0.70"/>
    <numeric name="velocity_limit:stick_joint" data="0.90"/>
    <numeric name="velocity_limit:bucket_joint" data="1.40"/>
    <!-- Joint acceleration limits [rad/s^2] for planning: how fast the valves and the pumps'
         flow may change the joint speeds (hydraulic flow ramps, a smooth ride for the cab).
         The efforts usually bind first with a full bucket (swing: about 0.42 rad/s^2 at full
         reach from 80 kN*m). Used by the planner's time-optimal timing, not by the simulator. -->
    <numeric name="acceleration_limit:swing_joint" data="1.0"/>
    <numeric name="acceleration_limit:boom_joint" data="1.0"/>
    <numeric name="acceleration_limit:stick_joint" data="1.5"/>
    <numeric name="acceleration_limit:bucket_joint" data="3.0"/>
  </custom>

  <worldbody>
    <!-- base_link: the undercarriage. Origin on the ground, on the swing axis. Fixed to world. -->
    <body name="base_link" pos="0 0 0">
      <inertial pos="0 0 0.5" mass="8500" diaginertia="9000 15000 21000"/>
      <geom class="machine" name="track_left" type="box" pos="0 1.15 0.45" size="2.225 0.3 0.45"
            rgba="0.15 0.15 0.15 1"/>
      <geom class="machine" name="track_right" type="box" pos="0 -1.15 0.45" size="2.225 0.3 0.45"
            rgba="0.15 0.15 0.15 1"/>
      <geom class="machine" name="car_body" type="box" pos="0 0 0.75" size="1.2 0.85 0.25"
            rgba="0.2 0.2 0.2 1"/>

      <!-- turret (upper structure): house, counterweight (tail radius 2.75 m) and cab. -->
      <body name="turret" pos="0 0 1.0">
        <joint name="swing_joint" type="hinge" axis="0 0 1" limited="false" damping="4000"
               armature="20000" actuatorfrcrange="-80000 80000"/>
        <inertial pos="-0.95 0 0.6" mass="10300" diaginertia="7300 13400 18700"/>
        <geom class="machine" name="house" type="box" pos="-0.6 0 0.55" size="1.9 1.35 0.55"/>
        <geom class="machine" name="counterweight" type="box" pos="-2.4 0 0.65" size="0.35 1.3 0.5"
              rgba="0.25 0.25 0.25 1"/>
        <geom class="machine" name="excavator_cab" type="box" pos="0.6 0.85 1.6" size="0.5 0.45 0.5"
              rgba="0.6 0.75 0.85 1"/>

        <!-- Planar lasers (Hokuyo UTM-30LX-like), scan plane parallel to the ground.
             The site's x axis is the scan's 0-angle direction. -->
        <site class="sensor" name="laser_upper" pos="1.45 1.25 1.4"/>
        <site class="sensor" name="laser_lower" pos="1.45 -1.25 0.9"/>
        <!-- A low safety laser on the house's front, 1.1 m above the ground, under the boom's
             foot: the two above scan at 1.9 and 2.4 m, over a person's head and over a low
             object; this one sees people, low objects and poles (as safety scanners on the
             machine's front do, a metre or less up). -->
        <site class="sensor" name="laser_low" pos="1.45 0 0.1"/>
        <!-- Stereo pair on the cab roof, 0.5 m baseline, looking forward, pitched 12 deg down.
             MuJoCo cameras look along -z with +y up; fovy 73.74 deg gives fx = fy = 320 px at
             640x480, i.e. a 90 deg horizontal field of view. -->
        <camera name="stereo_left" pos="1.12 1.1 2.15" fovy="73.7398"
                xyaxes="0 -1 0 0.2079 0 0.9781"/>
        <camera name="stereo_right" pos="1.12 0.6 2.15" fovy="73.7398"
                xyaxes="0 -1 0 0.2079 0 0.9781"/>

        <!-- boom: 5.7 m foot-to-tip, bent ("banana") shape drawn with two capsules. -->
        <body name="boom" pos="0.5 0 1.0">
          <joint name="boom_joint" type="hinge" axis="0 1 0" range="-1.1345 0.9948" damping="20000"
                 armature="30000" actuatorfrcrange="-550000 550000"/>
          <inertial pos="2.8 0 0.3" mass="1800" diaginertia="150 4900 4900"/>
          <geom class="machine" name="boom_lower" type="capsule" fromto="0 0 0 3.0 0 0.75"
                size="0.33"/>
          <geom class="machine" name="boom_upper" type="capsule" fromto="3.0 0 0.75 5.7 0 0"
                size="0.28"/>
          <!-- Boom stereo pair, for the soil: on the boom's left side near its tip (5.3 m out),
               0.5 m baseline across the boom, looking 95 deg down from its axis (a little back
               towards the machine). At the dump the boom tip is high over the truck's near
               side: the pair looks down into the bed (68 % of it seen over a pass, where a pair
               on the cab sees the walls from below their top); while the bucket digs it looks
               down onto the pile's face. CMU's autonomous loader (Stentz et al. 1998) scanned
               the dig face and the truck from sensors on the boom for the same reason. -->
          <camera name="boom_stereo_left" pos="5.3 0.85 0.35" fovy="73.7398"
                  xyaxes="0 -1 0 0.9962 0 -0.0872"/>
          <camera name="boom_stereo_right" pos="5.3 0.35 0.35" fovy="73.7398"
                  xyaxes="0 -1 0 0.9962 0 -0.0872"/>

          <!-- stick (arm): 2.9 m from the boom tip to the bucket pivot. -->
          <body name="stick" pos="5.7 0 0">
            <joint name="stick_joint" type="hinge" axis="0 1 0" range="0.5934 2.6878"
                   damping="8000" armature="8000" actuatorfrcrange="-250000 250000"/>
            <inertial pos="1.3 0 0" mass="900" diaginertia="40 820 820"/>
            <geom class="machine" name="stick" type="capsule" fromto="-0.45 0 0.1 2.75 0 0"
                  size="0.22"/>

            <!-- bucket: pivot at the body origin (the task-space point), tip radius 1.5 m.
                 The cavity lies on the +z side of the pivot-tip chord (local x); its mouth faces
                 local -z. Curled (q near pi) the mouth faces up; at q near 1 it dumps. -->
            <body name="bucket" pos="2.9 0 0">
              <joint name="bucket_joint" type="hinge" axis="0 1 0" range="-0.6283 2.3736"
                     damping="2000" armature="2000" actuatorfrcrange="-90000 90000"/>
              <inertial pos="0.8 0 0.5" mass="850" diaginertia="175 230 260"/>
              <geom class="machine" name="bucket_rear" type="box" pos="0.07 0 0.4"
                    size="0.05 0.6 0.4" rgba="0.55 0.45 0.12 1"/>
              <geom class="machine" name="bucket_shell" type="box" pos="0.8 0 0.84"
                    size="0.78 0.6 0.04" rgba="0.55 0.45 0.12 1"/>
              <geom class="machine" name="bucket_lip" type="box" pos="1.53 0 0.4"
                    size="0.04 0.6 0.4" rgba="0.55 0.45 0.12 1"/>
              <geom class="machine" name="bucket_side_left" type="box" pos="0.8 0.58 0.4"
                    size="0.78 0.02 0.4" rgba="0.55 0.45 0.12 1"/>
              <geom class="machine" name="bucket_side_right" type="box" pos="0.8 -0.58 0.4"
                    size="0.78 0.02 0.4" rgba="0.55 0.45 0.12 1"/>
              <site name="bucket_tip" pos="1.5 0 0" size="0.05" rgba="1 0 0 1" group="3"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="boom" body2="bucket"/>
    <exclude body1="turret" body2="stick"/>
    <exclude body1="base_link" body2="turret"/>
  </contact>

  <actuator>
    <!-- Effort inputs [N*m], one per joint, in joint order. Limits match actuatorfrcrange. -->
    <motor name="swing_motor" joint="swing_joint" ctrlrange="-80000 80000"/>
    <motor name="boom_motor" joint="boom_joint" ctrlrange="-550000 550000"/>
    <motor name="stick_motor" joint="stick_joint" ctrlrange="-250000 250000"/>
    <motor name="bucket_motor" joint="bucket_joint" ctrlrange="-90000 90000"/>
  </actuator>
</mujoco>
