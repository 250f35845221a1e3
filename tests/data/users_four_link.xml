<!-- A user's own 4-link arm, written by hand from assets/README.md's requirements
     only: hinge joints about z in one chain, a site named finger at the tip, a mocap
     body named target. No shared defaults, no servo/motor classes, no cameras: arm_mj
     supplies the actuator numbers and frames the views from the reach. Links of
     0.15, 0.12, 0.08 and 0.05 m; joint ranges in radians. -->
<mujoco model="users_four_link">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast"/>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="1 1 0.01" pos="0 0 -0.03" rgba="0.2 0.25 0.3 1" contype="0" conaffinity="0"/>
    <body name="target" mocap="true" pos="0.2 0.1 0">
      <geom name="target" type="box" size="0.02 0.02 0.001" rgba="0.9 0.15 0.15 0.7" contype="0" conaffinity="0"/>
    </body>
    <body name="link1">
      <joint name="j1" type="hinge" axis="0 0 1" damping="0.2" armature="0.001"/>
      <geom type="capsule" fromto="0 0 0 0.15 0 0" size="0.01" contype="0" conaffinity="0"/>
      <body name="link2" pos="0.15 0 0">
        <joint name="j2" type="hinge" axis="0 0 1" range="-2.5 2.5" damping="0.2" armature="0.001"/>
        <geom type="capsule" fromto="0 0 0 0.12 0 0" size="0.01" contype="0" conaffinity="0"/>
        <body name="link3" pos="0.12 0 0">
          <joint name="j3" type="hinge" axis="0 0 1" range="-2.5 2.5" damping="0.2" armature="0.001"/>
          <geom type="capsule" fromto="0 0 0 0.08 0 0" size="0.01" contype="0" conaffinity="0"/>
          <body name="link4" pos="0.08 0 0">
            <joint name="j4" type="hinge" axis="0 0 1" range="-2.5 2.5" damping="0.2" armature="0.001"/>
            <geom type="capsule" fromto="0 0 0 0.05 0 0" size="0.01" contype="0" conaffinity="0"/>
            <site name="finger" pos="0.05 0 0" size="0.008"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
