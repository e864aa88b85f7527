<!--
  The built-in office with the robot, for looking at in MuJoCo's viewer:
    python -m mujoco.viewer --mjcf=assets/scene.xml
  The robot file is attached (MJCF <model>/<attach>) rather than <include>d: both
  files define default classes named "visual" and "collision", and attaching
  prefixes the robot's with "pioneer/", exactly as sim.make_world does. The
  mount frame puts the robot at the office's custom numeric "start" (1.5, 1.8, 90°).
  sim.make_world never loads this file: it attaches pioneer.xml to office.xml itself.
-->
<mujoco model="sonarsift_office_scene">
  <include file="office.xml"/>

  <option timestep="0.01" integrator="implicitfast" cone="elliptic"/>

  <asset>
    <model name="pioneer" file="pioneer.xml"/>
  </asset>

  <worldbody>
    <frame name="pioneer_mount" pos="1.5 1.8 0" quat="0.7071068 0 0 0.7071068">
      <attach model="pioneer" body="base" prefix="pioneer/"/>
    </frame>
  </worldbody>

  <keyframe>
    <!-- The robot's own "pioneer/home" holds it at the world origin; this one at the mount. -->
    <key name="home" qpos="1.5 1.8 0 0.7071068 0 0 0.7071068 0 0" ctrl="0 0"/>
  </keyframe>
</mujoco>
