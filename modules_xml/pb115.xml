<mujoco model="pb115">
  <!-- 2-DOF PowerBall-like joint module, data of IMPROV PB23 (timor-python): the input
       flange turns about the module axis (j1), the ball tilts the output flange (j2). -->
  <compiler angle="radian"/>
  <asset>
    <mesh name="pb115_flange_in" file="meshes/pb115_flange_in.stl"/>
    <mesh name="pb115_ball" file="meshes/pb115_ball.stl"/>
    <mesh name="pb115_flange_out" file="meshes/pb115_flange_out.stl"/>
  </asset>
  <worldbody>
    <body name="in">
      <site name="proximal" quat="0 1 0 0"/>
      <inertial pos="0 0 0.0175" mass="0.1" diaginertia="4.0833333e-05 4.0833333e-05 6.125e-05"/>
      <geom name="in_visual" type="mesh" mesh="pb115_flange_in" contype="0" conaffinity="0" group="2" rgba="0.6 0.62 0.66 1"/>
      <geom name="in_collision" type="cylinder" size="0.035 0.0175" pos="0 0 0.0175" group="3"/>
      <body name="ball" pos="0 0.0748 0.0748" quat="0.7071067811865476 -0.7071067811865476 0 0">
        <joint name="j1" type="hinge" pos="0 0.0748 -0.0748" axis="0 -1 0" range="-2.9671 2.9671"
               actuatorfrcrange="-40.0 40.0" armature="0.17" frictionloss="2.12" damping="4.45"/>
        <inertial pos="0 0.012 -0.063" mass="1.6" diaginertia="0.011395556 0.0099555556 0.0028444444"/>
        <geom name="ball_visual" type="mesh" mesh="pb115_ball" contype="0" conaffinity="0" group="2" rgba="0.15 0.35 0.75 1"/>
        <geom name="ball_collision" type="sphere" size="0.07" pos="0 0 -0.0898" group="3"/>
        <body name="out">
          <joint name="j2" type="hinge" axis="0 0 1" range="-2.9671 2.9671"
                 actuatorfrcrange="-40.0 40.0" armature="0.17" frictionloss="2.33" damping="4.67"/>
          <inertial pos="0 0 -0.0175" mass="0.1" diaginertia="3.07e-05 3.07e-05 3.31e-05"/>
          <geom name="out_visual" type="mesh" mesh="pb115_flange_out" contype="0" conaffinity="0" group="2" rgba="0.6 0.62 0.66 1"/>
          <geom name="out_collision" type="cylinder" size="0.035 0.0175" pos="0 0 -0.0175" group="3"/>
          <site name="distal"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
