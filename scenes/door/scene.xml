<mujoco model="door_scene">
  <!-- The paper's BMW task: press insulation along a curved path on a car-door frame. -->
  <compiler angle="radian" meshdir="meshes"/>
  <asset>
    <mesh name="door" file="door.stl"/>
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="door" pos="0.53 0 0.35" quat="1 0 0 0">
      <geom name="door" type="mesh" mesh="door" rgba="0.3 0.35 0.45 1"/>
      <site name="door_frame" size="0.01" rgba="1 0 0 1"/>
      <body name="door_stand" pos="0.07 0 -0.265">
        <geom name="door_stand" type="box" size="0.03 0.08 0.085" rgba="0.4 0.4 0.4 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
