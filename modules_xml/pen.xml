<mujoco model="pen">
  <!-- Spring-loaded pen: the tip slides along the tool axis (z). q = 0 is fully extended,
       q = -0.02 fully pressed in; the preloaded spring (1000 N/m, relaxed at q = +0.01)
       pushes 10 N extended, 20 N at mid travel (q = -0.01), 30 N fully pressed. -->
  <compiler angle="radian"/>
  <asset>
    <mesh name="pen_body" file="meshes/pen_body.stl"/>
    <mesh name="pen_tip" file="meshes/pen_tip.stl"/>
  </asset>
  <worldbody>
    <body name="housing">
      <site name="proximal" quat="0 1 0 0"/>
      <inertial pos="0 0 0.05" mass="0.35" diaginertia="0.00035 0.00035 0.00008"/>
      <geom name="housing_visual" type="mesh" mesh="pen_body" contype="0" conaffinity="0" group="2" rgba="0.9 0.55 0.1 1"/>
      <geom name="housing_collision" type="cylinder" size="0.02 0.06" pos="0 0 0.06" group="3"/>
      <body name="tip" pos="0 0 0.12">
        <joint name="slide" type="slide" axis="0 0 1" range="-0.02 0" stiffness="1000" springref="0.01" damping="5" frictionloss="0.2"/>
        <inertial pos="0 0 0.0" mass="0.05" diaginertia="6e-06 6e-06 1.6e-06"/>
        <geom name="tip_visual" type="mesh" mesh="pen_tip" contype="0" conaffinity="0" group="2" rgba="0.1 0.1 0.1 1"/>
        <geom name="tip_collision" type="capsule" size="0.008 0.012" pos="0 0 0.0" group="3"/>
        <site name="tcp" pos="0 0 0.02"/>
      </body>
    </body>
  </worldbody>
</mujoco>
