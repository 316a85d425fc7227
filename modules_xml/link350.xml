<mujoco model="link350">
  <!-- 0.35 m arch link, mesh and mass data of IMPROV L1 (timor-python). Both flanges face
       -z; the distal flange sits 0.35 m along -y. -->
  <compiler angle="radian"/>
  <asset>
    <mesh name="link350_shell" file="meshes/link350.stl"/>
  </asset>
  <worldbody>
    <body name="link">
      <site name="proximal" quat="0 1 0 0"/>
      <inertial pos="0 -0.175 0.0132" mass="1.62" fullinertia="0.074338 0.017132 0.074338 1e-06 -6e-06 0.003742"/>
      <geom name="link_visual" type="mesh" mesh="link350_shell" pos="0 -0.35 0" quat="0 1 0 0" contype="0" conaffinity="0" group="2" rgba="0.8 0.8 0.82 1"/>
      <geom name="link_collision" type="capsule" size="0.045 0.175" pos="0 -0.175 0.03" quat="0.7071067811865476 -0.7071067811865476 0 0" group="3"/>
      <site name="distal" pos="0 -0.35 0" quat="0 1 0 0"/>
    </body>
  </worldbody>
</mujoco>
