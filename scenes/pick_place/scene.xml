<mujoco model="pick_place_scene">
  <!-- Pick a 40 mm cube from the pick shelf and place it on the place shelf. -->
  <compiler angle="radian" meshdir="meshes"/>
  <asset>
    <mesh name="object" file="object.stl"/>
    <mesh name="pad" file="pad.stl"/>
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <body name="table" pos="0.25 0 -0.025">
      <geom name="table" type="box" size="0.6 0.7 0.025" rgba="0.6 0.5 0.4 1"/>
    </body>
    <body name="pick_shelf" pos="0.355 -0.205 0.08">
      <geom name="pick_shelf" type="box" size="0.105 0.11 0.08" rgba="0.7 0.3 0.3 1"/>
    </body>
    <body name="place_shelf" pos="0.355 0.205 0.08">
      <geom name="place_shelf" type="box" size="0.105 0.11 0.08" rgba="0.3 0.7 0.3 1"/>
    </body>
    <body name="pick_pad" pos="0.36 -0.21 0.16" quat="0.996194698 0 0 0.0871557427">
      <geom name="pick_pad" type="mesh" mesh="pad" contype="0" conaffinity="0" rgba="1 0 0 1"/>
      <site name="pick" size="0.005"/>
    </body>
    <body name="place_pad" pos="0.36 0.2 0.16" quat="0.999048222 0 0 -0.0436193874">
      <geom name="place_pad" type="mesh" mesh="pad" contype="0" conaffinity="0" rgba="0 1 0 1"/>
      <site name="place" size="0.005"/>
    </body>
    <body name="object" pos="0.36 -0.21 0.18" quat="0.996194698 0 0 0.0871557427">
      <freejoint name="object"/>
      <geom name="object" type="mesh" mesh="object" mass="0.1" rgba="0.2 0.4 0.9 1"/>
    </body>
  </worldbody>
</mujoco>
