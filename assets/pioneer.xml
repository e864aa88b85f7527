<!--
  Pioneer 3-DX-like differential-drive robot for sonarsift.
  Frame: body "base" origin on the floor under the wheel axle midpoint (the
  centre of rotation), x forward, y left, z up; metres, kilograms.
  Sonar layout: ARIA's p3dx.p (16 transducers, front and rear arcs).
  Stereo pair: parallel optical axes; the right camera sits at +baseline along
  the left camera's x axis (to the robot's right). make_world rewrites the
  camera fovy, positions (baseline) and the sonar site heights from WorldConfig.
-->
<mujoco model="pioneer">
  <compiler angle="radian" autolimits="true"/>

  <asset>
    <material name="body_red" rgba="0.72 0.08 0.06 1"/>
    <material name="plate_black" rgba="0.08 0.08 0.08 1"/>
    <material name="tire" rgba="0.05 0.05 0.05 1"/>
    <material name="hub" rgba="0.75 0.75 0.72 1"/>
    <material name="sonar_gold" rgba="0.85 0.68 0.25 1"/>
    <material name="camera_grey" rgba="0.25 0.25 0.28 1"/>
  </asset>

  <default>
    <default class="pioneer">
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" rgba="0.3 0.6 0.3 0.5"/>
        <default class="wheel">
          <!-- An ellipsoid tyre (the cylinder's outline) touches the floor at one point:
               a cylinder's flat patch gives several contacts that scrub when turning. -->
          <geom type="ellipsoid" size="0.0975 0.0975 0.0235" zaxis="0 1 0" friction="1.0 0.01 0.001"
            condim="3" mass="0.8"/>
        </default>
        <default class="caster">
          <!-- condim 1: a frictionless point contact stands in for the swivel caster; priority
               makes it win over the floor's condim (MuJoCo otherwise takes the larger). -->
          <geom type="sphere" size="0.04" condim="1" priority="1" mass="0.4"/>
        </default>
      </default>
      <default class="sonar">
        <site type="cylinder" size="0.02 0.005" zaxis="1 0 0" group="4" rgba="0.85 0.68 0.25 1"/>
      </default>
      <default class="drive">
        <joint type="hinge" axis="0 1 0" damping="0.01" armature="0.002"/>
      </default>
      <default class="motor">
        <velocity kv="4" ctrlrange="-22 22" forcerange="-3 3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="pioneer">
      <freejoint name="root"/>
      <site name="base_site" pos="0 0 0" size="0.01" group="4"/>
      <!-- Collision chassis: x [-0.265, 0.185], y ±0.145, z [0.095, 0.245]. -->
      <geom name="chassis" class="collision" type="box" pos="-0.04 0 0.17" size="0.225 0.145 0.075"
        mass="5"/>
      <!-- The batteries ride low at the back, as on a Pioneer: they put the centre of mass
           d = 0.098 m behind the axle at h = 0.142 m, so the motors' hardest stop (2 x 3 N m
           on 0.0975 m wheels, 11 kg: 5.6 m/s^2) stays below the tip-over deceleration g d / h
           (6.8 m/s^2). With the chassis' mass at its centre (d = 0.04 m) a stop from 0.75 m/s
           pitched the ring 29 degrees, into the floor. Mass only: it touches nothing. -->
      <geom name="battery_mass" type="box" contype="0" conaffinity="0" group="3" pos="-0.2 0 0.135"
        size="0.04 0.1 0.04" mass="4"/>
      <geom name="caster" class="caster" pos="-0.2 0 0.04"/>
      <geom name="chassis_visual" class="visual" type="box" pos="-0.04 0 0.17"
        size="0.225 0.145 0.075" material="body_red"/>
      <geom name="top_plate_visual" class="visual" type="box" pos="-0.04 0 0.25"
        size="0.23 0.15 0.005" material="plate_black"/>
      <geom name="caster_visual" class="visual" type="sphere" pos="-0.2 0 0.04" size="0.04"
        material="tire"/>
      <geom name="mast_visual" class="visual" type="cylinder" pos="0.1 0 0.32" size="0.012 0.07"
        material="camera_grey"/>
      <geom name="stereo_head_visual" class="visual" type="box" pos="0.12 0 0.4"
        size="0.025 0.09 0.02" material="camera_grey"/>
      <site name="sonar_00" class="sonar" pos="0.069 0.136 0.2" quat="0.707107 0 0 0.707107"/>
      <site name="sonar_01" class="sonar" pos="0.114 0.119 0.2" quat="0.906308 0 0 0.422618"/>
      <site name="sonar_02" class="sonar" pos="0.148 0.078 0.2" quat="0.965926 0 0 0.258819"/>
      <site name="sonar_03" class="sonar" pos="0.166 0.027 0.2" quat="0.996195 0 0 0.087156"/>
      <site name="sonar_04" class="sonar" pos="0.166 -0.027 0.2" quat="0.996195 0 0 -0.087156"/>
      <site name="sonar_05" class="sonar" pos="0.148 -0.078 0.2" quat="0.965926 0 0 -0.258819"/>
      <site name="sonar_06" class="sonar" pos="0.114 -0.119 0.2" quat="0.906308 0 0 -0.422618"/>
      <site name="sonar_07" class="sonar" pos="0.069 -0.136 0.2" quat="0.707107 0 0 -0.707107"/>
      <site name="sonar_08" class="sonar" pos="-0.157 -0.136 0.2" quat="0.707107 0 0 -0.707107"/>
      <site name="sonar_09" class="sonar" pos="-0.203 -0.119 0.2" quat="0.422618 0 0 -0.906308"/>
      <site name="sonar_10" class="sonar" pos="-0.237 -0.078 0.2" quat="0.258819 0 0 -0.965926"/>
      <site name="sonar_11" class="sonar" pos="-0.255 -0.027 0.2" quat="0.087156 0 0 -0.996195"/>
      <site name="sonar_12" class="sonar" pos="-0.255 0.027 0.2" quat="0.087156 0 0 0.996195"/>
      <site name="sonar_13" class="sonar" pos="-0.237 0.078 0.2" quat="0.258819 0 0 0.965926"/>
      <site name="sonar_14" class="sonar" pos="-0.203 0.119 0.2" quat="0.422618 0 0 0.906308"/>
      <site name="sonar_15" class="sonar" pos="-0.157 0.136 0.2" quat="0.707107 0 0 0.707107"/>
      <!-- Cameras look along their -z axis with +y up: xyaxes puts camera x to the robot's right. -->
      <camera name="left_cam" pos="0.15 0.06 0.4" xyaxes="0 -1 0 0 0 1" fovy="60"/>
      <camera name="right_cam" pos="0.15 -0.06 0.4" xyaxes="0 -1 0 0 0 1" fovy="60"/>
      <body name="left_wheel" pos="0 0.165 0.0975">
        <joint name="left_wheel" class="drive"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_tire_visual" class="visual" type="cylinder" size="0.0975 0.0235"
          zaxis="0 1 0" material="tire"/>
        <geom name="left_hub_visual" class="visual" type="cylinder" size="0.05 0.025" zaxis="0 1 0"
          material="hub"/>
      </body>
      <body name="right_wheel" pos="0 -0.165 0.0975">
        <joint name="right_wheel" class="drive"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_tire_visual" class="visual" type="cylinder" size="0.0975 0.0235"
          zaxis="0 1 0" material="tire"/>
        <geom name="right_hub_visual" class="visual" type="cylinder" size="0.05 0.025"
          zaxis="0 1 0" material="hub"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Wheel angular velocity targets, rad/s; make_world sets ctrlrange from WorldConfig. -->
    <velocity name="left_motor" class="motor" joint="left_wheel"/>
    <velocity name="right_motor" class="motor" joint="right_wheel"/>
  </actuator>

  <sensor>
    <jointvel name="left_wheel_vel" joint="left_wheel"/>
    <jointvel name="right_wheel_vel" joint="right_wheel"/>
    <framepos name="base_pos" objtype="site" objname="base_site"/>
    <framequat name="base_quat" objtype="site" objname="base_site"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0 1 0 0 0 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
