<!-- A Spot-like quadruped, primitive geoms only (proportions after the public Spot spec sheet).

Frames: torso frame x forward, y left, z up; hips (hx joints) at (+-0.30, +-0.055, 0), flexion (hy)
joints 0.11 m further out, thigh 0.32 m, shank 0.34 m to the foot centre, sphere feet r 0.03 m.
Joint signs: hy > 0 swings the thigh backward; kn < 0 bends the knee backward (Spot's convention).
Mass: torso 32.5 kg, each leg 4.5 kg (50.5 kg in all).

Contact bits (see sim/constants.py): robot geoms that collide have contype=2 conaffinity=1, so
they touch arena geoms (contype=1 conaffinity=1) but never each other. Only the torso, the
invisible bumper and the feet collide; the rest of the legs is visual.
Geom groups: torso 0, leg visuals 1, feet 2, bumper 3 (hidden). The arena uses 0 and 3, so a
lidar that casts at groups 0 and 3 only never sees the legs (the torso body is excluded by id).
Names here are mirrored in sim/constants.py; Python code never spells them.
-->
<mujoco model="spot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>

  <default>
    <default class="spot">
      <geom contype="0" conaffinity="0" group="1"/>
      <joint damping="0.2" armature="0.01"/>
      <site group="4" rgba="0 0 0 0"/>
      <default class="leg_visual">
        <geom rgba="0.13 0.13 0.14 1" density="0"/>
      </default>
      <default class="body_collision">
        <geom contype="2" conaffinity="1" group="0" condim="3" friction="0.6 0.005 0.0001"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.03" contype="2" conaffinity="1" group="2" condim="3"
              friction="0.9 0.005 0.0001" rgba="0.08 0.08 0.08 1" density="0"/>
      </default>
      <default class="foot_site">
        <site type="sphere" size="0.042"/>
      </default>
      <default class="hx">
        <joint axis="1 0 0" range="-0.785 0.785"/>
        <position kp="400" kv="8" inheritrange="1" forcerange="-60 60"/>
      </default>
      <default class="hy">
        <joint axis="0 1 0" range="-0.898 2.295"/>
        <position kp="400" kv="8" inheritrange="1" forcerange="-60 60"/>
      </default>
      <default class="kn">
        <joint axis="0 1 0" range="-2.793 -0.244"/>
        <position kp="400" kv="8" inheritrange="1" forcerange="-115 115"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="spot" pos="0 0 0.48" childclass="spot">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="32.5" diaginertia="0.25 2.27 2.36"/>
      <geom name="torso" class="body_collision" type="box" size="0.45 0.125 0.085" rgba="0.95 0.78 0.05 1"/>
      <!-- invisible bumper covering the legs' footprint, so walls stop the robot before its legs -->
      <geom name="bumper" class="body_collision" type="box" size="0.53 0.22 0.05" group="3" rgba="1 0 0 0.2"/>
      <geom class="leg_visual" type="box" size="0.06 0.1 0.05" pos="0.48 0 0.01" rgba="0.2 0.2 0.2 1"/>
      <geom class="leg_visual" type="cylinder" size="0.05 0.03" pos="0.05 0 0.115" rgba="0.2 0.2 0.2 1"/>
      <geom class="leg_visual" type="cylinder" size="0.008 0.1" pos="-0.25 0 0.185" rgba="0.2 0.2 0.2 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <site name="lidar" pos="0.05 0 0.145" size="0.01"/>
      <site name="antenna" pos="-0.25 0 0.285" size="0.01"/>
      <camera name="follow" mode="track" pos="-2.6 0 1.3" xyaxes="0 -1 0 0.42 0 0.91"/>
      <body name="fl_hip" pos="0.300 0.055 0">
        <inertial pos="0 0.050 0" mass="1.5" diaginertia="0.0025 0.0025 0.0025"/>
        <joint name="fl_hx" class="hx"/>
        <geom class="leg_visual" type="cylinder" size="0.05 0.05" pos="0 0.060 0" zaxis="0 1 0"/>
        <body name="fl_thigh" pos="0 0.110 0">
          <inertial pos="0 0 -0.16" mass="2.0" diaginertia="0.018 0.018 0.002"/>
          <joint name="fl_hy" class="hy"/>
          <geom class="leg_visual" type="capsule" size="0.04" fromto="0 0 0 0 0 -0.32"/>
          <body name="fl_shank" pos="0 0 -0.32">
            <inertial pos="0 0 -0.19" mass="1.0" diaginertia="0.011 0.011 0.0005"/>
            <joint name="fl_kn" class="kn"/>
            <geom class="leg_visual" type="capsule" size="0.022" fromto="0 0 0 0 0 -0.31"/>
            <geom name="fl_foot" class="foot" pos="0 0 -0.34"/>
            <site name="fl_foot_site" class="foot_site" pos="0 0 -0.34"/>
          </body>
        </body>
      </body>
      <body name="fr_hip" pos="0.300 -0.055 0">
        <inertial pos="0 -0.050 0" mass="1.5" diaginertia="0.0025 0.0025 0.0025"/>
        <joint name="fr_hx" class="hx"/>
        <geom class="leg_visual" type="cylinder" size="0.05 0.05" pos="0 -0.060 0" zaxis="0 1 0"/>
        <body name="fr_thigh" pos="0 -0.110 0">
          <inertial pos="0 0 -0.16" mass="2.0" diaginertia="0.018 0.018 0.002"/>
          <joint name="fr_hy" class="hy"/>
          <geom class="leg_visual" type="capsule" size="0.04" fromto="0 0 0 0 0 -0.32"/>
          <body name="fr_shank" pos="0 0 -0.32">
            <inertial pos="0 0 -0.19" mass="1.0" diaginertia="0.011 0.011 0.0005"/>
            <joint name="fr_kn" class="kn"/>
            <geom class="leg_visual" type="capsule" size="0.022" fromto="0 0 0 0 0 -0.31"/>
            <geom name="fr_foot" class="foot" pos="0 0 -0.34"/>
            <site name="fr_foot_site" class="foot_site" pos="0 0 -0.34"/>
          </body>
        </body>
      </body>
      <body name="hl_hip" pos="-0.300 0.055 0">
        <inertial pos="0 0.050 0" mass="1.5" diaginertia="0.0025 0.0025 0.0025"/>
        <joint name="hl_hx" class="hx"/>
        <geom class="leg_visual" type="cylinder" size="0.05 0.05" pos="0 0.060 0" zaxis="0 1 0"/>
        <body name="hl_thigh" pos="0 0.110 0">
          <inertial pos="0 0 -0.16" mass="2.0" diaginertia="0.018 0.018 0.002"/>
          <joint name="hl_hy" class="hy"/>
          <geom class="leg_visual" type="capsule" size="0.04" fromto="0 0 0 0 0 -0.32"/>
          <body name="hl_shank" pos="0 0 -0.32">
            <inertial pos="0 0 -0.19" mass="1.0" diaginertia="0.011 0.011 0.0005"/>
            <joint name="hl_kn" class="kn"/>
            <geom class="leg_visual" type="capsule" size="0.022" fromto="0 0 0 0 0 -0.31"/>
            <geom name="hl_foot" class="foot" pos="0 0 -0.34"/>
            <site name="hl_foot_site" class="foot_site" pos="0 0 -0.34"/>
          </body>
        </body>
      </body>
      <body name="hr_hip" pos="-0.300 -0.055 0">
        <inertial pos="0 -0.050 0" mass="1.5" diaginertia="0.0025 0.0025 0.0025"/>
        <joint name="hr_hx" class="hx"/>
        <geom class="leg_visual" type="cylinder" size="0.05 0.05" pos="0 -0.060 0" zaxis="0 1 0"/>
        <body name="hr_thigh" pos="0 -0.110 0">
          <inertial pos="0 0 -0.16" mass="2.0" diaginertia="0.018 0.018 0.002"/>
          <joint name="hr_hy" class="hy"/>
          <geom class="leg_visual" type="capsule" size="0.04" fromto="0 0 0 0 0 -0.32"/>
          <body name="hr_shank" pos="0 0 -0.32">
            <inertial pos="0 0 -0.19" mass="1.0" diaginertia="0.011 0.011 0.0005"/>
            <joint name="hr_kn" class="kn"/>
            <geom class="leg_visual" type="capsule" size="0.022" fromto="0 0 0 0 0 -0.31"/>
            <geom name="hr_foot" class="foot" pos="0 0 -0.34"/>
            <site name="hr_foot_site" class="foot_site" pos="0 0 -0.34"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="fl_hx" joint="fl_hx" class="hx"/>
    <position name="fl_hy" joint="fl_hy" class="hy"/>
    <position name="fl_kn" joint="fl_kn" class="kn"/>
    <position name="fr_hx" joint="fr_hx" class="hx"/>
    <position name="fr_hy" joint="fr_hy" class="hy"/>
    <position name="fr_kn" joint="fr_kn" class="kn"/>
    <position name="hl_hx" joint="hl_hx" class="hx"/>
    <position name="hl_hy" joint="hl_hy" class="hy"/>
    <position name="hl_kn" joint="hl_kn" class="kn"/>
    <position name="hr_hx" joint="hr_hx" class="hx"/>
    <position name="hr_hy" joint="hr_hy" class="hy"/>
    <position name="hr_kn" joint="hr_kn" class="kn"/>
  </actuator>

  <sensor>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_accel" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <touch name="fl_touch" site="fl_foot_site"/>
    <touch name="fr_touch" site="fr_foot_site"/>
    <touch name="hl_touch" site="hl_foot_site"/>
    <touch name="hr_touch" site="hr_foot_site"/>
  </sensor>

  <keyframe>
    <key name="home"
         qpos="0 0 0.48 1 0 0 0  0 0.853 -1.642  0 0.853 -1.642  0 0.853 -1.642  0 0.853 -1.642"
         ctrl="0 0.853 -1.642  0 0.853 -1.642  0 0.853 -1.642  0 0.853 -1.642"/>
  </keyframe>
</mujoco>
