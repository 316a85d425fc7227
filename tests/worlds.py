"""Generated task worlds nobody shipped, written through the public file formats only.

``make_wipe(root, ...)`` writes a scene folder a user could have written: ``task.toml``,
``scene.xml`` (a tilted plate on a post at a new pose), ``frames.json`` (the production
situation) and ``demos/`` (seeded synthetic demonstrations, :func:`flexauto.demos.synthetic.
demonstrate`, of a straight pressing stroke across the plate, each with the plate somewhere
else). The pen presses ``force`` newtons along its axis, rotation about it free. Keywords vary
the world: the plate's pose, tilt, stroke length, force, number of demonstrations and what the
files say, so tests can build a harder or a broken one.

``make_transfer`` writes a gripper world (a cube between shelves) and ``make_relay`` a task
through three independently moving frames (the pen over three pads, in metres or, with
``scale``, a capture system's millimetres).

Used by ``tests/test_world_chain.py`` (learn -> reproduce -> synthesize -> check -> run through
the CLI) and by hand (``python tests/worlds.py OUT``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from flexauto.demos.io import frames_to_json, write_csv
from flexauto.demos.synthetic import demonstrate
from flexauto.geometry import SE3

__all__ = ["PLATE", "make_relay", "make_transfer", "make_wipe", "plate_pose"]

PLATE = (0.40, 0.12, 0.20, 35.0, 20.0)  # shipped situation: x, y, z [m], tilt, yaw [deg]
DEMO_PLATES = (  # the demonstrated situations (x, y, z, tilt, yaw) around it
    (0.38, 0.10, 0.19, 30.0, 15.0),
    (0.42, 0.15, 0.21, 40.0, 25.0),
    (0.41, 0.08, 0.20, 33.0, 10.0),
    (0.37, 0.14, 0.22, 38.0, 28.0),
)


def _quat(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of rotation matrices (M, 3, 3), sign-continuous with w >= 0 first."""
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(R).as_quat()
    q = xyzw[..., [3, 0, 1, 2]]
    return q * np.where(q[..., :1] < 0, -1.0, 1.0)


def plate_pose(x: float, y: float, z: float, tilt_deg: float, yaw_deg: float) -> SE3:
    """Plate frame: z out of the plate surface, tilted ``tilt`` towards the robot (about the
    plate's y), then turned ``yaw`` about the world z; origin at the surface centre."""
    t, w = np.deg2rad(tilt_deg), np.deg2rad(yaw_deg)
    Ry = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    Rz = np.array([[np.cos(w), -np.sin(w), 0], [np.sin(w), np.cos(w), 0], [0, 0, 1]])
    return SE3(Rz @ Ry, [x, y, z])


def _minjerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def wipe_motion(pose: SE3, stroke: float) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    """Approach from 6 cm above the plate, press a stroke along plate y, retreat (world)."""

    def motion(s: np.ndarray) -> dict[str, np.ndarray]:
        u = _minjerk((s - 0.15) / 0.7)
        y = stroke * (u - 0.5)
        x = 0.01 * np.sin(np.pi * u)
        lift = 0.06 * (1 - _minjerk(s / 0.15)) + 0.06 * _minjerk((s - 0.85) / 0.15)
        local = np.column_stack([x, y, lift])
        # tool z into the plate (-plate z), tool x along the stroke
        Rl = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # columns x, y, z
        R = pose.rotation @ Rl
        contact = _minjerk((s - 0.1) / 0.05) * (1 - _minjerk((s - 0.85) / 0.05))
        n = np.outer(contact, R[:, 2])
        pos = pose.apply(local)
        return {"position": pos, "quaternion": _quat(np.repeat(R[None], len(s), 0)), "normal": n}

    return motion


def _f(v: np.ndarray | list[float]) -> str:
    return " ".join(f"{float(x):.9g}" for x in v)


def _toml_vec(v: np.ndarray | list[float]) -> str:
    return "[" + ", ".join(f"{float(x):.9g}" for x in v) + "]"


SCENE_XML = """<mujoco model="wipe_scene">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="plate" pos="{pos}" quat="{quat}">
      <geom name="plate" type="box" pos="0 0 -0.006" size="0.09 0.14 0.006"/>
      <body name="plate_post" pos="0 0 -0.05">
        <geom name="plate_post" type="box" size="0.02 0.02 0.03"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def make_wipe(
    root: Path,
    *,
    seed: int = 7,
    plate: tuple[float, float, float, float, float] = PLATE,
    demos: tuple[tuple[float, float, float, float, float], ...] = DEMO_PLATES,
    stroke: float = 0.16,
    force: float = 10.0,
    duration: float = 4.0,
    required_dof: int = 5,
    samples: int = 12,
    extra_task: str = "",
    obstacle: tuple[float, float, float, float] | None = None,
) -> Path:
    """Write a wipe world into ``root`` (created); returns ``root``.

    Args:
        root: Scene folder to write.
        seed: Seed of the synthetic demonstrator.
        plate: The production situation (x, y, z [m], tilt, yaw [deg]).
        demos: The demonstrated situations, one demonstration each.
        stroke: Stroke length along the plate [m].
        force: Pressing force along the pen axis [N].
        duration: Nominal duration of a demonstration [s].
        required_dof: ``[task] required_dof``.
        samples: ``[task] samples``.
        extra_task: TOML lines appended to ``[task]`` verbatim.
        obstacle: A box ``post`` standing in the world (x, y, z of its centre, half size
            [m]), listed among the scene's collision bodies (None: none).
    """
    rng = np.random.default_rng(seed)
    root = Path(root)
    (root / "demos").mkdir(parents=True, exist_ok=True)
    for k, spec in enumerate(demos, start=1):
        pose = plate_pose(*spec)
        cols = demonstrate(wipe_motion(pose, stroke), duration, rng)
        write_csv(root / "demos" / f"wipe_{k}.csv", cols)
        (root / "demos" / f"wipe_{k}.frames.json").write_text(frames_to_json({"plate": pose}))
    shipped = plate_pose(*plate)
    (root / "frames.json").write_text(frames_to_json({"plate": shipped}))
    xml = SCENE_XML.format(pos=_f(shipped.translation), quat=_f(shipped.quaternion))
    bodies = '"plate", "plate_post"'
    if obstacle is not None:
        *centre, half = obstacle
        box = f'<geom name="post" type="box" size="{half} {half} {half}"/>'
        post = f'    <body name="post" pos="{_f(centre)}">\n      {box}\n    </body>\n'
        xml, bodies = xml.replace("  </worldbody>", post + "  </worldbody>"), bodies + ', "post"'
    (root / "scene.xml").write_text(xml)
    (root / "task.toml").write_text(
        "[task]\n"
        'name = "wipe"\n'
        'tool = "pen"\n'
        f"required_dof = {required_dof}\n"
        "free_tool_axis_rotation = true\n"
        f"wrench = [0.0, 0.0, {force}, 0.0, 0.0, 0.0]\n"
        f"samples = {samples}\n"
        f"duration = {duration}\n"
        'demos = "demos"\n'
        'frames = "frames.json"\n'
        f"{extra_task}"
        "\n[robot]\n"
        "base_position = [0.0, 0.0, 0.0]\n"
        "base_quaternion = [1.0, 0.0, 0.0, 0.0]\n"
        "\n[scene]\n"
        'mjcf = "scene.xml"\n'
        f"collision_bodies = [{bodies}]\n"
        "\n[frames.plate]\n"
        f"position = {_toml_vec(shipped.translation)}\n"
        f"quaternion = {_toml_vec(shipped.quaternion)}\n"
    )
    return root


if __name__ == "__main__":
    print(make_wipe(Path(sys.argv[1])))


# ---------------------------------------------------------------- transfer (gripper)

GRASP = np.array([0.0, 0.0, 0.025])  # tcp 5 mm above the centre of a 40 mm cube [m]
GRASP_Q = np.array([0.0, 1.0, 0.0, 0.0])  # tcp z down


def _pad(x: float, y: float, z: float, yaw_deg: float) -> SE3:
    w = np.deg2rad(yaw_deg)
    return SE3(np.array([[np.cos(w), -np.sin(w), 0], [np.sin(w), np.cos(w), 0], [0, 0, 1]]),
               [x, y, z])  # fmt: skip


def transfer_motion(pick: SE3, place: SE3, above: float = 0.1) -> Callable[..., dict]:
    """Above pick -> grasp (grip rises at s = 0.22) -> lift -> transit -> place (grip falls at
    s = 0.78) -> lift, as the shipped pick-and-place but between pads at other heights."""
    gp, gq = pick.apply(GRASP[None]), _quat(pick.rotation[None] @ _rx_pi())
    lp, lq = place.apply(GRASP[None]), _quat(place.rotation[None] @ _rx_pi())
    from flexauto.geometry import qconj, qexp, qlog, qmul

    def motion(s: np.ndarray) -> dict[str, np.ndarray]:
        up = np.array([0.0, 0.0, 1.0])
        h = above * (1 - _minjerk(s / 0.14)) + above * _minjerk((s - 0.30) / 0.12)
        h2 = above * (1 - _minjerk((s - 0.58) / 0.12)) + above * _minjerk((s - 0.86) / 0.14)
        a = _minjerk((s - 0.42) / 0.16)[:, None]
        pos = (1 - a) * (gp + h[:, None] * up) + a * (lp + h2[:, None] * up)
        rel = qlog(qmul(qconj(gq), lq))
        q = qmul(gq, qexp(a * rel))
        grip = ((s >= 0.22) & (s < 0.78)).astype(float)
        return {"position": pos, "quaternion": q, "grip": grip}

    return motion


def _rx_pi() -> np.ndarray:
    return np.diag([1.0, -1.0, -1.0])


TRANSFER_XML = """<mujoco model="transfer_scene">
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body name="pick_shelf" pos="{ps_pos}">
      <geom name="pick_shelf" type="box" size="0.08 0.08 {ps_h}"/>
    </body>
    <body name="place_shelf" pos="{qs_pos}">
      <geom name="place_shelf" type="box" size="0.08 0.08 {qs_h}"/>
    </body>
    <body name="pick_pad" pos="{pick_pos}" quat="{pick_quat}">
      <geom type="box" size="0.03 0.03 0.001" pos="0 0 0.001" contype="0" conaffinity="0"/>
      <site name="pick" size="0.005"/>
    </body>
    <body name="place_pad" pos="{place_pos}" quat="{place_quat}">
      <geom type="box" size="0.03 0.03 0.001" pos="0 0 0.001" contype="0" conaffinity="0"/>
      <site name="place" size="0.005"/>
    </body>
    <body name="object" pos="{obj_pos}" quat="{pick_quat}">
      <freejoint name="object"/>
      <geom name="object" type="box" size="0.02 0.02 0.02" mass="{mass}"/>
    </body>
  </worldbody>
</mujoco>
"""


def make_transfer(
    root: Path,
    *,
    seed: int = 11,
    pick: tuple[float, float, float, float] = (0.34, -0.18, 0.10, 15.0),
    place: tuple[float, float, float, float] = (0.30, 0.22, 0.22, -20.0),
    spread: float = 0.03,
    mass: float = 0.1,
    duration: float = 6.0,
) -> Path:
    """Write a gripper transfer world into ``root``: a 40 mm cube from a low pick shelf to a
    high place shelf (heights, poses and yaw unlike the shipped pick-and-place); 4
    demonstrations (2 pick x 2 place pads ``spread`` apart), the shipped frames between."""
    rng = np.random.default_rng(seed)
    root = Path(root)
    (root / "demos").mkdir(parents=True, exist_ok=True)
    offsets = ((-spread, -spread / 2, -8.0), (spread, spread / 2, 8.0))
    k = 0
    for dx, dy, dw in offsets:
        for ex, ey, ew in offsets:
            k += 1
            p = _pad(pick[0] + dx, pick[1] + dy, pick[2], pick[3] + dw)
            q = _pad(place[0] + ex, place[1] - ey, place[2], place[3] - ew)
            cols = demonstrate(transfer_motion(p, q), duration, rng)
            write_csv(root / "demos" / f"tr_{k}.csv", cols)
            (root / "demos" / f"tr_{k}.frames.json").write_text(
                frames_to_json({"pick": p, "place": q})
            )
    p, q = _pad(*pick), _pad(*place)
    (root / "frames.json").write_text(frames_to_json({"pick": p, "place": q}))
    (root / "scene.xml").write_text(TRANSFER_XML.format(
        ps_pos=_f([pick[0], pick[1], pick[2] / 2]), ps_h=f"{pick[2] / 2:.9g}",
        qs_pos=_f([place[0], place[1], place[2] / 2]), qs_h=f"{place[2] / 2:.9g}",
        pick_pos=_f(p.translation), pick_quat=_f(p.quaternion),
        place_pos=_f(q.translation), place_quat=_f(q.quaternion),
        obj_pos=_f(p.apply(np.array([0.0, 0.0, 0.02]))), mass=mass,
    ))  # fmt: skip
    event = "tcp_position = [0, 0, 0.025]\ntcp_quaternion = [0, 1, 0, 0]\n"
    (root / "task.toml").write_text(
        '[task]\nname = "transfer"\ntool = "gripper"\nrequired_dof = 6\n'
        "free_tool_axis_rotation = false\n"
        f"wrench = [0, 0, {-mass * 9.81:.6g}, 0, 0, 0]\n"
        'wrench_while = "grip"\nsamples = 16\n'
        f'duration = {duration}\ndemos = "demos"\nframes = "frames.json"\nobject = "object"\n'
        f"object_mass = {mass}\n"
        f'\n[[task.events]]\nname = "pick"\nframe = "pick"\ngrip = "rise"\n{event}'
        f'\n[[task.events]]\nname = "place"\nframe = "place"\ngrip = "fall"\n{event}'
        "\n[robot]\nbase_position = [0.0, 0.0, 0.0]\nbase_quaternion = [1.0, 0.0, 0.0, 0.0]\n"
        '\n[scene]\nmjcf = "scene.xml"\ncollision_bodies = ["pick_shelf", "place_shelf"]\n'
        f"\n[frames.pick]\nposition = {_toml_vec(p.translation)}\n"
        f"quaternion = {_toml_vec(p.quaternion)}\n"
        f"\n[frames.place]\nposition = {_toml_vec(q.translation)}\n"
        f"quaternion = {_toml_vec(q.quaternion)}\n"
    )
    return root


# ---------------------------------------------------------------- relay (three frames)

RELAY = {
    "a": (0.38, -0.20, 0.12, 0.0),
    "b": (0.50, 0.0, 0.22, 30.0),
    "c": (0.36, 0.22, 0.10, -20.0),
}


def relay_motion(frames: dict[str, SE3], rise: float = 0.05) -> Callable[..., dict]:
    """Tool z down: from 3 cm above pad ``a`` through 3 cm above pad ``b`` to 3 cm above pad
    ``c`` (each pose fixed to its pad, turned with it about the pad's z), the path lifted
    ``rise`` between pads: a curved path through three frames that move independently."""
    from flexauto.geometry import qconj, qexp, qlog, qmul

    keys = ("a", "b", "c")
    pts = [frames[k].apply(np.array([[0.0, 0.0, 0.03]]))[0] for k in keys]
    qs = [_quat(frames[k].rotation[None] @ _rx_pi())[0] for k in keys]

    def motion(s: np.ndarray) -> dict[str, np.ndarray]:
        u = 2.0 * np.clip(s, 0.0, 1.0)  # 0..1 a -> b, 1..2 b -> c
        seg = np.minimum(u.astype(int), 1)
        w = _minjerk(u - seg)[:, None]
        p0, p1 = np.array(pts)[seg], np.array(pts)[seg + 1]
        lift = rise * np.sin(np.pi * (u - seg))[:, None] * np.array([0.0, 0.0, 1.0])
        q0, q1 = np.array(qs)[seg], np.array(qs)[seg + 1]
        rel = qlog(qmul(qconj(q0), q1))
        return {"position": (1 - w) * p0 + w * p1 + lift, "quaternion": qmul(q0, qexp(w * rel))}

    return motion


def relay_frames(rng: np.random.Generator, spread: float = 0.04, turn: float = 25.0) -> dict:
    """Pads ``a``, ``b``, ``c`` near ``RELAY``, each shifted up to ``spread`` [m] in x, y and
    turned up to ``turn`` [deg] about z, independently."""
    out = {}
    for k, (x, y, z, w) in RELAY.items():
        dx, dy = rng.uniform(-spread, spread, 2)
        out[k] = _pad(x + dx, y + dy, z, w + rng.uniform(-turn, turn))
    return out


def make_relay(root: Path, *, seed: int = 5, n_demos: int = 6, scale: float = 1.0) -> Path:
    """Write a three-frame world into ``root``: the pen carried over three pads (no contact,
    ``relay_motion``), ``n_demos`` demonstrations for independent pad poses
    (``relay_frames``), the production pads drawn from the same distribution. ``scale``
    multiplies every position written to the demonstration CSVs and frames files (1000: a
    capture system's millimetres)."""
    rng = np.random.default_rng(seed)
    root = Path(root)
    (root / "demos").mkdir(parents=True, exist_ok=True)

    def scaled(frames: dict[str, SE3]) -> dict[str, SE3]:
        return {k: SE3(f.rotation, f.translation * scale) for k, f in frames.items()}

    for k in range(1, n_demos + 1):
        frames = relay_frames(rng)
        cols = demonstrate(relay_motion(frames), 4.0, rng)
        cols = {c: v * scale if c in ("x", "y", "z") else v for c, v in cols.items()}
        write_csv(root / "demos" / f"relay_{k}.csv", cols)
        (root / "demos" / f"relay_{k}.frames.json").write_text(frames_to_json(scaled(frames)))
    shipped = relay_frames(rng)
    (root / "frames.json").write_text(frames_to_json(shipped))
    frames_toml = "".join(
        f"\n[frames.{k}]\nposition = {_toml_vec(f.translation)}\n"
        f"quaternion = {_toml_vec(f.quaternion)}\n"
        for k, f in shipped.items()
    )
    (root / "task.toml").write_text(
        '[task]\nname = "relay"\ntool = "pen"\nrequired_dof = 5\n'
        "free_tool_axis_rotation = true\nwrench = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n"
        'samples = 12\nduration = 4.0\ndemos = "demos"\nframes = "frames.json"\n'
        "\n[robot]\nbase_position = [0.0, 0.0, 0.0]\nbase_quaternion = [1.0, 0.0, 0.0, 0.0]\n"
        + frames_toml
    )
    return root
