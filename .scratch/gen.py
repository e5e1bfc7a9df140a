import sys
HEAD = '''<!-- {name}: {desc} See docs/robots.md. -->
<mujoco model="{name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{dt}" iterations="4" ls_iterations="6" solver="Newton" integrator="implicitfast"/>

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
    <joint damping="{damp}" armature="{arm}"/>
    <position kp="{kp}" forcerange="-{fmax} {fmax}"/>
    <default class="collide">
      <geom contype="2" conaffinity="0"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0.5 -0.5 2" dir="-0.2 0.2 -1" directional="true" diffuse="0.7 0.7 0.7"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="2"/>
    <camera name="front" pos="0.75 -0.75 0.45" xyaxes="0.707 0.707 0 -0.25 0.25 0.93"/>

    <body name="torso" pos="0 0 {tz}">
      <freejoint name="root"/>
      <camera name="track" pos="0.75 -0.75 0.15" xyaxes="0.707 0.707 0 -0.25 0.25 0.93" mode="track"/>
      <geom name="torso" class="collide" type="box" size="0.05 0.07 0.05" mass="1.0" material="body"/>
      <geom name="battery" class="collide" type="box" size="0.04 0.06 0.02" pos="0 0 0.07"
            mass="0.4" material="battery"/>
{legs}    </body>
  </worldbody>

  <actuator>
{acts}  </actuator>

  <keyframe>
    <key name="stand" qpos="0 0 {kz} 1 0 0 0  {zeros}" ctrl="{czeros}"/>
  </keyframe>
</mujoco>
'''
# joints: list of (suffix, axis, range); the ankle roll sits above the foot
FM=0.1
FW=0.032
def leg(side, y, joints, pad):
    s = side[0]
    out = []
    ind = ' ' * pad
    out.append(f'{ind}<body name="{s}_hip" pos="0 {y} -0.06">')
    depth = 1
    for j, (nm, axis, rng, where) in enumerate(joints):
        if where == 'hip':
            out.append(f'{ind}  <joint name="{s}_{nm}" type="hinge" axis="{axis}" range="-{rng} {rng}"/>')
    out.append(f'{ind}  <geom name="{s}_hip" type="sphere" size="0.018" mass="0.05" material="limb"/>')
    out.append(f'{ind}  <geom name="{s}_leg" type="capsule" fromto="0 0 -0.01 0 0 -0.2" size="0.014" mass="0.15" material="limb"/>')
    out.append(f'{ind}  <body name="{s}_foot" pos="0 0 -0.215">')
    for nm, axis, rng, where in joints:
        if where == 'ankle':
            out.append(f'{ind}    <joint name="{s}_{nm}" type="hinge" axis="{axis}" range="-{rng} {rng}"/>')
    out.append(f'{ind}    <geom name="{s}_foot" class="collide" type="box" pos="0 0 -0.015" size="0.055 {FW} 0.01" mass="{FM}" material="{s}foot"/>')
    out.append(f'{ind}    <site name="{side}_foot" pos="0 0 -0.025" size="0.005"/>')
    out.append(f'{ind}  </body>')
    out.append(f'{ind}</body>')
    return '\n'.join(out) + '\n'

def build(name, desc, joints, dt, kp, fmax, damp, arm):
    legs = leg('right', -0.045, joints, 6) + leg('left', 0.045, joints, 6)
    acts = ''
    for s in 'rl':
        for nm, axis, rng, where in joints:
            acts += f'    <position name="{s}_{nm}" joint="{s}_{nm}" ctrlrange="-{rng} {rng}"/>\n'
    n = 2 * len(joints)
    return HEAD.format(name=name, desc=desc, dt=dt, kp=kp, fmax=fmax, damp=damp, arm=arm,
                       tz=0.30, kz=0.2995, legs=legs, acts=acts, zeros=' '.join(['0'] * n),
                       czeros=' '.join(['0'] * n))
