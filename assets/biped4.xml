<!-- biped4: a 4-motor toy biped (hip yaw + ankle roll per leg). See docs/robots.md. -->
<mujoco model="biped4">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.02" iterations="4" ls_iterations="6" solver="Newton" integrator="implicitfast"/>

  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <global offwidth="800" offheight="600" azimuth="140" elevation="-20"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.70 0.72 0.75"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.05"/>
    <material name="body" rgba="0.20 0.45 0.80 1"/>
    <material name="battery" rgba="0.25 0.25 0.28 1"/>
    <material name="limb" rgba="0.85 0.85 0.88 1"/>
    <material name="rfoot" rgba="0.85 0.30 0.25 1"/>
    <material name="lfoot" rgba="0.25 0.70 0.35 1"/>
  </asset>

  <default>
    <!-- Only torso and feet touch the floor: they have contype 2, the floor conaffinity 2. -->
    <geom contype="0" conaffinity="0" friction="1.0 0.02 0.001"/>
    <joint damping="0.5" armature="0.01"/>
    <position kp="30" forcerange="-4 4"/>
    <default class="collide">
      <geom contype="2" conaffinity="0"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0.5 -0.5 2" dir="-0.2 0.2 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="2"/>
    <camera name="front" pos="0.75 -0.75 0.45" xyaxes="0.707 0.707 0 -0.25 0.25 0.93"/>

    <body name="torso" pos="0 0 0.3">
      <freejoint name="root"/>
      <camera name="track" pos="0.75 -0.75 0.15" xyaxes="0.707 0.707 0 -0.25 0.25 0.93" mode="track"/>
      <geom name="torso" class="collide" type="box" size="0.05 0.07 0.05" mass="1.0" material="body"/>
      <geom name="battery" class="collide" type="box" size="0.04 0.06 0.02" pos="0 0 0.07"
            mass="0.4" material="battery"/>
      <body name="r_hip" pos="0 -0.045 -0.06">
        <joint name="r_hip_yaw" type="hinge" axis="0 0 1" range="-0.6 0.6"/>
        <geom name="r_hip" type="sphere" size="0.018" mass="0.05" material="limb"/>
        <geom name="r_leg" type="capsule" fromto="0 0 -0.01 0 0 -0.2" size="0.014" mass="0.15" material="limb"/>
        <body name="r_foot" pos="0 0 -0.215">
          <joint name="r_ankle_roll" type="hinge" axis="1 0 0" range="-0.5 0.5"/>
          <geom name="r_foot" type="box" pos="0 0 -0.015" size="0.055 0.032 0.01" mass="0.1" material="rfoot"/>
          <geom name="r_sole0" class="collide" type="sphere" size="0.006" pos="0.049 0.026 -0.019" mass="0" material="rfoot"/>
          <geom name="r_sole1" class="collide" type="sphere" size="0.006" pos="0.049 -0.026 -0.019" mass="0" material="rfoot"/>
          <geom name="r_sole2" class="collide" type="sphere" size="0.006" pos="-0.049 0.026 -0.019" mass="0" material="rfoot"/>
          <geom name="r_sole3" class="collide" type="sphere" size="0.006" pos="-0.049 -0.026 -0.019" mass="0" material="rfoot"/>
          <site name="right_foot" pos="0 0 -0.025" size="0.005"/>
        </body>
      </body>
      <body name="l_hip" pos="0 0.045 -0.06">
        <joint name="l_hip_yaw" type="hinge" axis="0 0 1" range="-0.6 0.6"/>
        <geom name="l_hip" type="sphere" size="0.018" mass="0.05" material="limb"/>
        <geom name="l_leg" type="capsule" fromto="0 0 -0.01 0 0 -0.2" size="0.014" mass="0.15" material="limb"/>
        <body name="l_foot" pos="0 0 -0.215">
          <joint name="l_ankle_roll" type="hinge" axis="1 0 0" range="-0.5 0.5"/>
          <geom name="l_foot" type="box" pos="0 0 -0.015" size="0.055 0.032 0.01" mass="0.1" material="lfoot"/>
          <geom name="l_sole0" class="collide" type="sphere" size="0.006" pos="0.049 0.026 -0.019" mass="0" material="lfoot"/>
          <geom name="l_sole1" class="collide" type="sphere" size="0.006" pos="0.049 -0.026 -0.019" mass="0" material="lfoot"/>
          <geom name="l_sole2" class="collide" type="sphere" size="0.006" pos="-0.049 0.026 -0.019" mass="0" material="lfoot"/>
          <geom name="l_sole3" class="collide" type="sphere" size="0.006" pos="-0.049 -0.026 -0.019" mass="0" material="lfoot"/>
          <site name="left_foot" pos="0 0 -0.025" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="r_hip_yaw" joint="r_hip_yaw" ctrlrange="-0.6 0.6"/>
    <position name="r_ankle_roll" joint="r_ankle_roll" ctrlrange="-0.5 0.5"/>
    <position name="l_hip_yaw" joint="l_hip_yaw" ctrlrange="-0.6 0.6"/>
    <position name="l_ankle_roll" joint="l_ankle_roll" ctrlrange="-0.5 0.5"/>
  </actuator>

  <keyframe>
    <key name="stand" qpos="0 0 0.2995 1 0 0 0  0 0 0 0" ctrl="0 0 0 0"/>
  </keyframe>
</mujoco>
