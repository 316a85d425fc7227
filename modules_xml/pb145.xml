<mujoco model="pb145">
  <!-- 2-DOF PowerBall-like joint module, data of IMPROV PB21 (timor-python): the input
       flange turns about the module axis (j1), the ball tilts the output flange (j2). -->
  <compiler angle="radian"/>
  <asset>
    <mesh name="pb145_flange_in" file="meshes/pb145_flange_in.stl"/>
    <mesh name="pb145_ball" file="meshes/pb145_ball.stl"/>
    <mesh name="pb145_flange_out" file="meshes/pb145_flange_out.stl"/>
  </asset>
  <worldbody>
    <body name="in">
      <site name="proximal" quat="0 1 0 0"/>
      <inertial pos="0 0 0.0225" mass="0.3" diaginertia="0.0002025 0.0002025 0.00030375"/>
      <geom name="in_visual" type="mesh" mesh="pb145_flange_in" contype="0" conaffinity="0" group="2" rgba="0.6 0.62 0.66 1"/>
      <geom name="in_collision" type="cylinder" size="0.045 0.0225" pos="0 0 0.0225" group="3"/>
      <body name="ball" pos="0 0.1013 0.1013" quat="0.7071067811865476 -0.7071067811865476 0 0">
        <joint name="j1" type="hinge" pos="0 0.1013 -0.1013" axis="0 -1 0" range="-2.9671 2.9671"
               actuatorfrcrange="-75.504 75.504" armature="1.3388800" frictionloss="7.14" damping="15.68"/>
        <inertial pos="0 0.018 -0.082" mass="3.4" diaginertia="0.03731194871794872 0.03295471794871795 0.009587128205128206"/>
        <geom name="ball_visual" type="mesh" mesh="pb145_ball" contype="0" conaffinity="0" group="2" rgba="0.15 0.35 0.75 1"/>
        <geom name="ball_collision" type="sphere" size="0.09" pos="0 0 -0.1163" group="3"/>
        <body name="out">
          <joint name="j2" type="hinge" axis="0 0 1" range="-2.9671 2.9671"
                 actuatorfrcrange="-75.504 75.504" armature="1.3388800" frictionloss="5.1" damping="13.91"/>
          <inertial pos="0 0 -0.0225" mass="0.2" diaginertia="0.000135 0.000135 0.0002025"/>
          <geom name="out_visual" type="mesh" mesh="pb145_flange_out" contype="0" conaffinity="0" group="2" rgba="0.6 0.62 0.66 1"/>
          <geom name="out_collision" type="cylinder" size="0.045 0.0225" pos="0 0 -0.0225" group="3"/>
          <site name="distal"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
