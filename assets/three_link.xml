<!-- Planar 3-link arm: the course report's extension (links 0.1 m, base at the origin). -->
<mujoco model="three_link">
  <include file="common.xml"/>

  <worldbody>
    <include file="scene.xml"/>
    <camera name="top" pos="0 0 0.85" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="perspective" pos="0 -0.6 0.55" xyaxes="1 0 0 0 0.67 0.74" fovy="45"/>
    <geom name="base" class="joint_marker" size="0.02 0.015" contype="0" conaffinity="0"/>
    <body name="upper_arm" childclass="arm">
      <joint name="shoulder" class="shoulder"/>
      <geom name="upper_arm" class="link" fromto="0 0 0 0.1 0 0"/>
      <body name="forearm" pos="0.1 0 0">
        <joint name="elbow" class="elbow"/>
        <geom name="elbow" class="joint_marker"/>
        <geom name="forearm" class="link" fromto="0 0 0 0.1 0 0"/>
        <body name="hand" pos="0.1 0 0">
          <joint name="wrist" class="wrist"/>
          <geom name="wrist" class="joint_marker"/>
          <geom name="hand" class="link" fromto="0 0 0 0.1 0 0"/>
          <site name="finger" pos="0.1 0 0" size="0.008" rgba="0.2 0.8 0.3 1"/>
        </body>
      </body>
    </body>
  </worldbody>

  <keyframe>
    <key name="home" qpos="0 0 0" mpos="-0.1 -0.1 0"/>
  </keyframe>
</mujoco>
