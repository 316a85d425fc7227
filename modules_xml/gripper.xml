<mujoco model="gripper">
  <!-- Two-finger pickup tool: each finger slides towards the tool axis (0 = open, 48 mm
       between the fingers; 0.025 = closed). The tcp lies between the finger tips.
       Finger pads (priority 1: their contact parameters are used, not mixed with the
       object's): a stiff contact (solref 1 ms: the stiffest MuJoCo keeps at the twin's 0.5 ms
       step, two steps) of impedance 0.999-0.9999. With MuJoCo's default soft contact (0.02 s,
       0.9-0.95) a held object creeps: the friction constraint's regularisation lets it slip
       at a speed proportional to its load (a 0.1 kg cube in a 2 x 20 N squeeze slid 1.9 mm/s
       down the grip and fell out of a 51 s transport); with solref 4 ms it moved 0.3 mm in that
       run, and in the demo's 5.5 s pick-and-place 0.11 mm across and 0.2 mm up the grip (the
       placement's largest term once the grasp and release follow task.toml's events); with
       1 ms 0.02 / 0.03 mm. -->
  <compiler angle="radian"/>
  <asset>
    <mesh name="gripper_palm" file="meshes/gripper_palm.stl"/>
    <mesh name="gripper_finger" file="meshes/gripper_finger.stl"/>
  </asset>
  <worldbody>
    <body name="palm">
      <site name="proximal" quat="0 1 0 0"/>
      <inertial pos="0 0 0.03" mass="0.6" diaginertia="0.00045 0.00035 0.0005"/>
      <geom name="palm_visual" type="mesh" mesh="gripper_palm" contype="0" conaffinity="0" group="2" rgba="0.3 0.3 0.32 1"/>
      <geom name="palm_collision" type="box" size="0.035 0.04 0.025" pos="0 0 0.025" group="3"/>
      <body name="finger_l" pos="0.03 0 0.05">
        <joint name="finger_l" type="slide" axis="-1 0 0" range="0 0.025" actuatorfrcrange="-40 40" damping="2" armature="0.01"/>
        <inertial pos="0 0 0.03" mass="0.05" diaginertia="1.8e-05 1.6e-05 3e-06"/>
        <geom name="finger_l_visual" type="mesh" mesh="gripper_finger" contype="0" conaffinity="0" group="2" rgba="0.75 0.2 0.2 1"/>
        <geom name="finger_l_collision" type="box" size="0.006 0.012 0.03" pos="0 0 0.03" group="3" priority="1" solref="0.001 1" solimp="0.999 0.9999 0.001 0.5 2"/>
      </body>
      <body name="finger_r" pos="-0.03 0 0.05">
        <joint name="finger_r" type="slide" axis="1 0 0" range="0 0.025" actuatorfrcrange="-40 40" damping="2" armature="0.01"/>
        <inertial pos="0 0 0.03" mass="0.05" diaginertia="1.8e-05 1.6e-05 3e-06"/>
        <geom name="finger_r_visual" type="mesh" mesh="gripper_finger" contype="0" conaffinity="0" group="2" rgba="0.75 0.2 0.2 1"/>
        <geom name="finger_r_collision" type="box" size="0.006 0.012 0.03" pos="0 0 0.03" group="3" priority="1" solref="0.001 1" solimp="0.999 0.9999 0.001 0.5 2"/>
      </body>
      <site name="tcp" pos="0 0 0.09"/>
    </body>
  </worldbody>
</mujoco>
