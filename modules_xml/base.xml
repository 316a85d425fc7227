<mujoco model="base">
  <!-- Fixed robot base plate. Its body frame is the robot's base pose; the distal connector
       (z up) takes the first joint module. -->
  <compiler angle="radian"/>
  <asset>
    <mesh name="base_shell" file="meshes/base.stl"/>
  </asset>
  <worldbody>
    <body name="base">
      <inertial pos="0 0 0.02" mass="4.0" diaginertia="0.0125 0.0125 0.0242"/>
      <geom name="base_visual" type="mesh" mesh="base_shell" contype="0" conaffinity="0" group="2" rgba="0.25 0.25 0.28 1"/>
      <geom name="base_collision" type="cylinder" size="0.11 0.025" pos="0 0 0.025" group="3" rgba="0.25 0.25 0.28 0.3"/>
      <site name="distal" pos="0 0 0.05"/>
    </body>
  </worldbody>
</mujoco>
