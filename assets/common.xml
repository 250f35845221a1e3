<!-- Shared by every arm: compiler, timing, look, and the physics numbers by role.
     The numbers and where they come from are in README.md beside this file. -->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <!-- 5 ms physics step: 20 steps per 0.1 s control step. implicitfast integrates
       joint damping implicitly, so the heavily damped joints stay stable. -->
  <option timestep="0.005" integrator="implicitfast"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.12 0.16 0.22" rgb2="0.18 0.22 0.28"
             width="300" height="300" mark="edge" markrgb="0.25 0.3 0.36"/>
    <material name="grid" texture="grid" texrepeat="8 8" texuniform="true"/>
    <material name="link" rgba="0.85 0.6 0.25 1"/>
    <material name="joint" rgba="0.3 0.3 0.35 1"/>
    <material name="target" rgba="0.9 0.15 0.15 0.7"/>
  </asset>

  <default>
    <default class="arm">
      <!-- Planar arm: every joint a hinge about the vertical axis. Damping and
           armature (reflected rotor inertia) dominate the tiny link inertia, so a
           zero command stops a joint within ~0.02 s, well inside a control step. -->
      <joint type="hinge" axis="0 0 1" damping="0.2" armature="0.001"/>
      <!-- No contacts: the tutorial's arm passes through itself, and so does ours. -->
      <geom contype="0" conaffinity="0" density="1000"/>
      <default class="link">
        <geom type="capsule" size="0.01" material="link"/>
      </default>
      <default class="joint_marker">
        <geom type="cylinder" size="0.014 0.012" material="joint"/>
      </default>
      <!-- The shoulder turns without limit, as the tutorial's does: a goal that circles
           the base never runs the arm into a stop it must unwind from. -->
      <default class="shoulder">
        <joint limited="false"/>
      </default>
      <!-- Elbow and wrist stop 20 degrees short of folding back onto the link,
           as a real arm's hard stops do. -->
      <default class="elbow">
        <joint range="-2.79 2.79"/>
      </default>
      <default class="wrist">
        <joint range="-2.79 2.79"/>
      </default>
      <!-- Actuators: arm_mj.models adds one per joint at load time, in the mode
           asked for, taking these classes' numbers. -->
      <default class="servo">
        <position kp="20" dampratio="1" forcerange="-1 1"/>
      </default>
      <default class="motor">
        <motor gear="0.3" ctrlrange="-1 1"/>
      </default>
    </default>
  </default>
</mujoco>
