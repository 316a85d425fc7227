"""Generate the shipped scenes ``scenes/door`` and ``scenes/pick_place`` (seeded).

Writes, for each scene: ``demos/<name>.csv`` + ``demos/<name>.frames.json`` (synthetic human
demonstrations of a ground-truth motion, see :mod:`flexauto.demos.synthetic`), ``frames.json``
(the production situation), ``task.toml``, ``scene.xml`` (MJCF) and ``meshes/*.stl`` (trimesh,
metres). The door scene also gets ``ground_truth.npz`` (``t, position, quaternion`` in the world
for the shipped door pose). Run from the repository root: ``python tools/make_scenes.py``.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from flexauto.demos.io import frames_to_json, write_csv
from flexauto.demos.preprocess import sign_continuous
from flexauto.demos.synthetic import demonstrate
from flexauto.geometry import SE3, qconj, qexp, qlog, qmul, rot_z

SEED = 20240613
ROOT = Path(__file__).resolve().parents[1]


def minjerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Sign-continuous (w, x, y, z) of rotation matrices (M, 3, 3)."""
    xyzw = Rotation.from_matrix(R).as_quat()
    return sign_continuous(xyzw[:, [3, 0, 1, 2]])


def transform(pose: SE3, pos: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return pose.apply(pos), qmul(pose.quaternion, quat)


def write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def toml_vec(v: np.ndarray | list[float]) -> str:
    return "[" + ", ".join(f"{float(x):.9g}" for x in v) + "]"


# ---------------------------------------------------------------- door


DOOR_POSE = SE3.from_pos_quat([0.53, 0.0, 0.35], [1.0, 0.0, 0.0, 0.0])
RY, RZ = 0.5, 0.8  # radii of curvature of the door surface [m]
DOOR_DURATION = 8.0  # nominal duration of a demonstration [s]


def door_surface(y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Depth x of the door surface (door frame: x into the door, away from the robot) [m]."""
    return y**2 / (2 * RY) + z**2 / (2 * RZ)


def door_local(s: np.ndarray) -> dict[str, np.ndarray]:
    """Ground truth in the door frame: approach, press along the curved path, retreat."""
    a0, a1 = 0.15, 0.85  # contact phase; the path starts moving while the pen comes down
    u = minjerk((s - 0.8 * a0) / (a1 - a0 + 0.4 * a0))
    y = -0.15 + 0.30 * u
    z = -0.07 + 0.13 * np.sin(np.pi * u)
    x = door_surface(y, z)
    n = np.column_stack([np.ones_like(y), -y / RY, -z / RZ])  # into the surface
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    tang = np.column_stack(
        [np.zeros_like(y), np.ones_like(y), 0.13 * np.pi / 0.3 * np.cos(np.pi * u)]
    )
    tang -= np.sum(tang * n, axis=1, keepdims=True) * n
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    R = np.stack([tang, np.cross(n, tang), n], axis=2)  # columns: tool x, y, z
    lift = 0.06 * (1.0 - minjerk(s / a0)) + 0.06 * minjerk((s - a1) / (1 - a1))
    pos = np.column_stack([x, y, z]) - lift[:, None] * n
    contact = minjerk((s - 0.6 * a0) / (0.4 * a0)) * (1.0 - minjerk((s - a1) / (0.4 * (1 - a1))))
    return {"position": pos, "quaternion": mat_to_quat(R), "normal": n * contact[:, None]}


def door_motion(pose: SE3) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    def motion(s: np.ndarray) -> dict[str, np.ndarray]:
        g = door_local(s)
        p, q = transform(pose, g["position"], g["quaternion"])
        return {"position": p, "quaternion": q, "normal": g["normal"] @ pose.rotation.T}

    return motion


def door_mesh() -> trimesh.Trimesh:
    """A curved door-frame panel, 20 mm thick, in the door frame."""
    ny, nz = 41, 31
    y, z = np.meshgrid(np.linspace(-0.25, 0.25, ny), np.linspace(-0.18, 0.18, nz), indexing="ij")
    front = np.column_stack([door_surface(y, z).ravel(), y.ravel(), z.ravel()])
    back = front + np.array([0.02, 0.0, 0.0])
    verts = np.vstack([front, back])
    idx = np.arange(ny * nz).reshape(ny, nz)
    faces = []
    for i in range(ny - 1):
        for j in range(nz - 1):
            a, b, c, d = idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]
            faces += [[a, b, c], [a, c, d]]
    off = ny * nz
    faces += [[f[0] + off, f[2] + off, f[1] + off] for f in faces]
    border = (
        list(idx[:, 0]) + list(idx[-1, 1:]) + list(idx[::-1, -1][1:]) + list(idx[0, ::-1][1:-1])
    )
    for k in range(len(border)):
        a, b = border[k], border[(k + 1) % len(border)]
        faces += [[a, b + off, b], [a, a + off, b + off]]
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    mesh.fix_normals()
    return mesh


DOOR_XML = """<mujoco model="door_scene">
  <!-- The paper's BMW task: press insulation along a curved path on a car-door frame. -->
  <compiler angle="radian" meshdir="meshes"/>
  <asset>
    <mesh name="door" file="door.stl"/>
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="door" pos="{pos}" quat="{quat}">
      <geom name="door" type="mesh" mesh="door" rgba="0.3 0.35 0.45 1"/>
      <site name="door_frame" size="0.01" rgba="1 0 0 1"/>
      <body name="door_stand" pos="0.07 0 -0.265">
        <geom name="door_stand" type="box" size="0.03 0.08 0.085" rgba="0.4 0.4 0.4 1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

DOOR_TOML = """# Door task (the paper's BMW scenario): press insulation along a curved door path.
# Generated by tools/make_scenes.py (seed {seed}); edit the generator, not this file.

[task]
name = "door"
tool = "pen"                      # spring-loaded pen, tcp at the tip, z into the surface
required_dof = 5
free_tool_axis_rotation = true    # rotation about the pen axis does not matter
wrench = [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]  # [N, N m] in the tcp frame, exerted on the door
samples = 20                      # poses the robot generator samples along the path
duration = {duration}                    # nominal task duration [s]
demos = "demos"
frames = "frames.json"            # the production situation, for `flexauto reproduce`
ground_truth = "ground_truth.npz" # generator's path (world) for the frame pose below

[robot]
base_position = [0.0, 0.0, 0.0]
base_quaternion = [1.0, 0.0, 0.0, 0.0]

[scene]
mjcf = "scene.xml"
collision_bodies = ["door", "door_stand"]

[frames.door]                     # door frame: x into the door, y lateral, z up
position = {pos}
quaternion = {quat}
"""


def make_door(root: Path, rng: np.random.Generator, seed: int = SEED) -> None:
    out = root / "scenes" / "door"
    demo_poses = [
        DOOR_POSE,
        SE3.from_pos_quat(
            [0.545, 0.03, 0.34], Rotation.from_euler("z", 6, degrees=True).as_quat()[[3, 0, 1, 2]]
        ),
        SE3.from_pos_quat(
            [0.52, -0.025, 0.36], Rotation.from_euler("z", -5, degrees=True).as_quat()[[3, 0, 1, 2]]
        ),
    ]
    for k, pose in enumerate(demo_poses, start=1):
        cols = demonstrate(door_motion(pose), DOOR_DURATION, rng)
        write_csv(out / "demos" / f"door_{k}.csv", cols)
        write_text(out / "demos" / f"door_{k}.frames.json", frames_to_json({"door": pose}))
    write_text(out / "frames.json", frames_to_json({"door": DOOR_POSE}))
    s = np.linspace(0.0, 1.0, 2001)
    gt = door_motion(DOOR_POSE)(s)
    np.savez(
        out / "ground_truth.npz",
        t=s * DOOR_DURATION,
        s=s,
        position=gt["position"],
        quaternion=gt["quaternion"],
    )
    (out / "meshes").mkdir(parents=True, exist_ok=True)
    door_mesh().export(out / "meshes" / "door.stl")
    q = DOOR_POSE.quaternion
    write_text(
        out / "scene.xml",
        DOOR_XML.format(
            pos=" ".join(f"{v:.9g}" for v in DOOR_POSE.translation),
            quat=" ".join(f"{v:.9g}" for v in q),
        ),
    )
    write_text(
        out / "task.toml",
        DOOR_TOML.format(
            seed=seed, duration=DOOR_DURATION, pos=toml_vec(DOOR_POSE.translation), quat=toml_vec(q)
        ),
    )


# ---------------------------------------------------------------- pick and place


PP_DURATION = 8.0
GRASP = np.array([0.0, 0.0, 0.025])  # tcp 5 mm above the cube centre (finger tips clear) [m]
GRASP_Q = np.array([0.0, 1.0, 0.0, 0.0])  # tcp z down (rotation by pi about frame x)
ABOVE = 0.12  # approach height above the grasp [m]
CUBE = 0.04  # cube edge [m]
MASS = 0.1  # cube mass [kg]
SHELF_TOP = 0.16  # height of the pick and place shelves [m]


def pad(x: float, y: float, yaw_deg: float) -> SE3:
    return SE3(rot_z(np.deg2rad(yaw_deg)), [x, y, SHELF_TOP])


# Within 0.35-0.44 m of the base axis: with the gripper pointing down at shelf height the
# paper's 6-DOF arm reaches about 0.26-0.51 m horizontally.
PICKS = [pad(0.32, -0.15, 0.0), pad(0.39, -0.19, 20.0), pad(0.34, -0.25, -25.0)]
PLACES = [pad(0.32, 0.15, 10.0), pad(0.39, 0.20, -15.0), pad(0.33, 0.26, 30.0)]
PICK_SHIPPED, PLACE_SHIPPED = pad(0.36, -0.21, 10.0), pad(0.36, 0.20, -5.0)


def pp_motion(pick: SE3, place: SE3) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    """Above pick -> grasp, hold (grip rises at s=0.22) -> lift -> transit -> place, hold (grip
    falls at s=0.78) -> lift."""
    gp, gq = transform(pick, GRASP[None], GRASP_Q[None])
    lp, lq = transform(place, GRASP[None], GRASP_Q[None])
    up = np.array([0.0, 0.0, 1.0])

    def motion(s: np.ndarray) -> dict[str, np.ndarray]:
        h = ABOVE * (1 - minjerk(s / 0.14)) + ABOVE * minjerk((s - 0.30) / 0.12)
        h2 = ABOVE * (1 - minjerk((s - 0.58) / 0.12)) + ABOVE * minjerk((s - 0.86) / 0.14)
        a = minjerk((s - 0.42) / 0.16)[:, None]
        pos = (1 - a) * (gp + h[:, None] * up) + a * (lp + h2[:, None] * up)
        rel = qlog(qmul(qconj(gq), lq))
        q = qmul(gq, qexp(a * rel))
        grip = ((s >= 0.22) & (s < 0.78)).astype(float)
        return {"position": pos, "quaternion": q, "grip": grip}

    return motion


PP_XML = """<mujoco model="pick_place_scene">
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
    <body name="pick_pad" pos="{pick_pos}" quat="{pick_quat}">
      <geom name="pick_pad" type="mesh" mesh="pad" contype="0" conaffinity="0" rgba="1 0 0 1"/>
      <site name="pick" size="0.005"/>
    </body>
    <body name="place_pad" pos="{place_pos}" quat="{place_quat}">
      <geom name="place_pad" type="mesh" mesh="pad" contype="0" conaffinity="0" rgba="0 1 0 1"/>
      <site name="place" size="0.005"/>
    </body>
    <body name="object" pos="{obj_pos}" quat="{pick_quat}">
      <freejoint name="object"/>
      <geom name="object" type="mesh" mesh="object" mass="{mass}" rgba="0.2 0.4 0.9 1"/>
    </body>
  </worldbody>
</mujoco>
"""

PP_TOML = """# Pick and place: move a 40 mm cube from the pick to the place location.
# Generated by tools/make_scenes.py (seed {seed}); edit the generator, not this file.
# 9 demonstrations = 3 pick x 3 place locations; the shipped frames are an unseen combination.

[task]
name = "pick_place"
tool = "gripper"                  # two-finger gripper, tcp between the fingertips, z down
required_dof = 6                  # the finger direction (rotation about z) must follow the cube
free_tool_axis_rotation = false
# [N, N m] in the tcp frame, exerted on the object while it is held (grip = 1): the tool holds
# the {mass} kg cube up against gravity, i.e. along world +z = tcp -z.
wrench = {wrench}
wrench_while = "grip"
samples = 20
duration = {duration}
demos = "demos"
frames = "frames.json"
object = "object"
object_mass = {mass}

[[task.events]]                   # the tcp pose (in the frame) when grip rises / falls
name = "pick"
frame = "pick"
grip = "rise"
tcp_position = {grasp}
tcp_quaternion = {grasp_q}

[[task.events]]
name = "place"
frame = "place"
grip = "fall"
tcp_position = {grasp}
tcp_quaternion = {grasp_q}

[robot]
base_position = [0.0, 0.0, 0.0]   # on the table top
base_quaternion = [1.0, 0.0, 0.0, 0.0]

[scene]
mjcf = "scene.xml"
collision_bodies = ["table", "pick_shelf", "place_shelf"]

[frames.pick]                     # pad top centre, z up, x along a cube face
position = {pick_pos}
quaternion = {pick_quat}

[frames.place]
position = {place_pos}
quaternion = {place_quat}
"""


def make_pick_place(root: Path, rng: np.random.Generator, seed: int = SEED) -> None:
    out = root / "scenes" / "pick_place"
    for i, pick in enumerate(PICKS, start=1):
        for j, place in enumerate(PLACES, start=1):
            cols = demonstrate(pp_motion(pick, place), PP_DURATION, rng)
            name = f"pp_{i}{j}"
            write_csv(out / "demos" / f"{name}.csv", cols)
            write_text(
                out / "demos" / f"{name}.frames.json",
                frames_to_json({"pick": pick, "place": place}),
            )
    shipped = {"pick": PICK_SHIPPED, "place": PLACE_SHIPPED}
    write_text(out / "frames.json", frames_to_json(shipped))
    (out / "meshes").mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=[CUBE] * 3).export(out / "meshes" / "object.stl")
    trimesh.creation.box(
        extents=[0.06, 0.06, 0.002],
        transform=trimesh.transformations.translation_matrix([0, 0, 0.001]),
    ).export(out / "meshes" / "pad.stl")
    f = lambda v: " ".join(f"{x:.9g}" for x in v)  # noqa: E731
    obj = PICK_SHIPPED.apply(np.array([0.0, 0.0, CUBE / 2]))  # cube resting on the pad
    write_text(
        out / "scene.xml",
        PP_XML.format(
            pick_pos=f(PICK_SHIPPED.translation),
            pick_quat=f(PICK_SHIPPED.quaternion),
            place_pos=f(PLACE_SHIPPED.translation),
            place_quat=f(PLACE_SHIPPED.quaternion),
            obj_pos=f(obj),
            mass=MASS,
        ),
    )
    write_text(
        out / "task.toml",
        PP_TOML.format(
            seed=seed,
            mass=MASS,
            wrench=toml_vec([0, 0, -MASS * 9.81, 0, 0, 0]),
            duration=PP_DURATION,
            grasp=toml_vec(GRASP),
            grasp_q=toml_vec(GRASP_Q),
            pick_pos=toml_vec(PICK_SHIPPED.translation),
            pick_quat=toml_vec(PICK_SHIPPED.quaternion),
            place_pos=toml_vec(PLACE_SHIPPED.translation),
            place_quat=toml_vec(PLACE_SHIPPED.quaternion),
        ),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=ROOT, help="repository root")
    parser.add_argument(
        "--seed", type=int, default=SEED, help=f"random seed (the shipped files use {SEED})"
    )
    args = parser.parse_args()
    make_door(args.root, np.random.default_rng(args.seed), args.seed)
    make_pick_place(args.root, np.random.default_rng(args.seed + 1), args.seed)
    print(f"wrote {args.root / 'scenes' / 'door'} and {args.root / 'scenes' / 'pick_place'}")


if __name__ == "__main__":
    main()
