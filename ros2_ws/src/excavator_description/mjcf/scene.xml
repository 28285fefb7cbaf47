<!--
  The simulated site: flat ground, the excavator (excavator.xml, the one machine model), and a
  dump truck on a mocap body so that its pose can be set at run time. The granular payload is
  added by excavator_sim.scene at load time (N spheres; see its parameters), and so are the
  obstacle slots: upright cylinders of class "obstacle" on mocap bodies, sized and placed at run
  time (/mujoco_sim/set_obstacles), parked under the ground while unused.

  truck frame: origin on the ground under the bed's centre, x along the truck (towards the cab).
  Patterned on a 3-axle, 15 to 20 t on-highway dump truck loaded by a 20 t excavator:
  bed 5.2 x 2.3 m inside, floor 1.45 m, wall top 2.5 m.
-->
<mujoco model="truck_loading_site">
  <include file="excavator.xml"/>

  <!-- 2 ms fixed step. CG with a loose tolerance: the payload contacts dominate the cost, and CG
       ran 1.6x faster than Newton here with the bucket full and swinging (bench/bench_sim.py). -->
  <option timestep="0.002" integrator="implicitfast" solver="CG" iterations="10"
          tolerance="1e-4" cone="pyramidal" gravity="0 0 -9.81"/>
  <size memory="64M"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="ground_tex" type="2d" builtin="checker" rgb1="0.45 0.38 0.28"
             rgb2="0.40 0.33 0.24" width="512" height="512" mark="random" random="0.05"
             markrgb="0.3 0.25 0.2"/>
    <material name="ground_mat" texture="ground_tex" texrepeat="40 40"/>
    <!-- A fine random texture on the truck gives the stereo matcher something to match. -->
    <texture name="truck_tex" type="2d" builtin="flat" rgb1="0.75 0.15 0.1" width="256"
             height="256" mark="random" random="0.25" markrgb="0.95 0.9 0.85"/>
    <material name="truck_mat" texture="truck_tex" texrepeat="3 3"/>
    <texture name="cab_tex" type="2d" builtin="flat" rgb1="0.2 0.3 0.7" width="256"
             height="256" mark="random" random="0.25" markrgb="0.9 0.9 0.9"/>
    <material name="cab_mat" texture="cab_tex" texrepeat="2 2"/>
    <!-- Obstacles (poles, people): high-visibility green with a random texture to match. -->
    <texture name="obstacle_tex" type="2d" builtin="flat" rgb1="0.55 0.85 0.15" width="128"
             height="128" mark="random" random="0.25" markrgb="0.1 0.1 0.1"/>
    <material name="obstacle_mat" texture="obstacle_tex" texrepeat="2 4"/>
  </asset>

  <default>
    <default class="truck">
      <geom contype="1" conaffinity="1" friction="0.8 0.01 0.001" material="truck_mat"/>
    </default>
    <!-- An obstacle slot's cylinder: it collides with the machine and the payload (a mocap body:
         kinematic, so nothing pushes it back). Its size is set at run time. -->
    <default class="obstacle">
      <geom type="cylinder" size="0.01 0.01" contype="1" conaffinity="1"
            friction="0.8 0.01 0.001" material="obstacle_mat"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 30" dir="0.3 0.2 -1" directional="true" diffuse="0.6 0.6 0.6"
           castshadow="true"/>
    <geom name="ground" type="plane" size="60 60 0.1" material="ground_mat" contype="1"
          conaffinity="1" friction="0.9 0.01 0.001"/>
    <camera name="overview" pos="-9 -11 11" xyaxes="0.77 -0.64 0 0.36 0.43 0.83"/>

    <body name="truck" mocap="true" pos="0 6 0">
      <geom class="truck" name="bed_floor" type="box" pos="0 0 1.4" size="2.65 1.2 0.05"/>
      <geom class="truck" name="bed_wall_left" type="box" pos="0 1.175 1.975" size="2.65 0.025 0.525"/>
      <geom class="truck" name="bed_wall_right" type="box" pos="0 -1.175 1.975" size="2.65 0.025 0.525"/>
      <geom class="truck" name="bed_wall_front" type="box" pos="2.625 0 1.975" size="0.025 1.2 0.525"/>
      <geom class="truck" name="bed_tailgate" type="box" pos="-2.625 0 1.975" size="0.025 1.2 0.525"/>
      <geom class="truck" name="truck_chassis" type="box" pos="0.6 0 1.0" size="3.6 0.55 0.3"
            rgba="0.15 0.15 0.15 1" material=""/>
      <geom class="truck" name="truck_cab" type="box" pos="3.45 0 1.75" size="0.6 1.2 1.05"
            material="cab_mat"/>
      <geom class="truck" name="wheel_rear1_l" type="cylinder" pos="-1.7 0.95 0.5" size="0.5 0.2"
            euler="1.5708 0 0" rgba="0.1 0.1 0.1 1" material=""/>
      <geom class="truck" name="wheel_rear1_r" type="cylinder" pos="-1.7 -0.95 0.5" size="0.5 0.2"
            euler="1.5708 0 0" rgba="0.1 0.1 0.1 1" material=""/>
      <geom class="truck" name="wheel_rear2_l" type="cylinder" pos="-0.5 0.95 0.5" size="0.5 0.2"
            euler="1.5708 0 0" rgba="0.1 0.1 0.1 1" material=""/>
      <geom class="truck" name="wheel_rear2_r" type="cylinder" pos="-0.5 -0.95 0.5" size="0.5 0.2"
            euler="1.5708 0 0" rgba="0.1 0.1 0.1 1" material=""/>
      <geom class="truck" name="wheel_front_l" type="cylinder" pos="3.4 0.95 0.5" size="0.5 0.2"
            euler="1.5708 0 0" rgba="0.1 0.1 0.1 1" material=""/>
      <geom class="truck" name="wheel_front_r" type="cylinder" pos="3.4 -0.95 0.5" size="0.5 0.2"
            euler="1.5708 0 0" rgba="0.1 0.1 0.1 1" material=""/>
    </body>
  </worldbody>

  <!-- The machine's brakes: hydraulic load-holding valves lock each joint where it is. The
       simulator activates them (setting polycoef[0] to the joint's position) when effort
       commands stop; with joint1 alone the constraint is joint1 = polycoef[0]. -->
  <equality>
    <joint name="brake_swing" joint1="swing_joint" polycoef="0 0 0 0 0" active="false"
           solref="0.005 1" solimp="0.995 0.999 0.001"/>
    <joint name="brake_boom" joint1="boom_joint" polycoef="0 0 0 0 0" active="false"
           solref="0.005 1" solimp="0.995 0.999 0.001"/>
    <joint name="brake_stick" joint1="stick_joint" polycoef="0 0 0 0 0" active="false"
           solref="0.005 1" solimp="0.995 0.999 0.001"/>
    <joint name="brake_bucket" joint1="bucket_joint" polycoef="0 0 0 0 0" active="false"
           solref="0.005 1" solimp="0.995 0.999 0.001"/>
  </equality>
</mujoco>
