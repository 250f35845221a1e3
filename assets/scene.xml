<!-- The world around an arm, included inside <worldbody>: floor, light and the
     goal. The goal is a mocap body, so its position is state (data.mocap_pos),
     saved with the physics state, never an edit of the model. -->
<mujoco>
  <light name="sun" pos="0 0 1.5" dir="0 0 -1" directional="true"/>
  <geom name="floor" type="plane" size="0.5 0.5 0.01" pos="0 0 -0.03" material="grid"
        contype="0" conaffinity="0"/>
  <body name="target" mocap="true" pos="-0.1 -0.1 0">
    <!-- The goal square: 0.04 m side (size is the half side), the tutorial's 40 px. -->
    <geom name="target" type="box" size="0.02 0.02 0.001" pos="0 0 -0.012" material="target"
          contype="0" conaffinity="0"/>
    <site name="target" type="sphere" size="0.004" rgba="1 1 1 1"/>
  </body>
</mujoco>
