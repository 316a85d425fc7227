"""What the shipped pick-and-place placement figure depends on (issue 10); prints the anatomy.

``flexauto demo`` reports where the twin set the cube down (``placed 0.26 mm`` in session 5,
0.61 mm in session 6, 0.017 mm since session 7's reproduction through ``task.toml``'s events,
:mod:`flexauto.pbd.events`, and stiffer finger pads). This tool asks what that figure measures.
From a demo folder (``--demo DIR``; default: a fresh ``flexauto demo --scene pick_place`` in a
temporary folder) it prints:

1. the reproduced trajectory's tcp at the two grip edges (grip rises / falls) against the event
   poses of ``task.toml`` (``[[task.events]]``): how far the task model misses the grasp and
   the release;
2. the placement's sensitivity: the twin run again (same robot, the trajectory's own timing)
   with the trajectory shifted by 0.5 mm along world x or y, once during the transport only
   (grasp unchanged, release moved) and once before it only (grasp moved, release unchanged);
3. the placement of the trajectory corrected to pass exactly through both event poses;
4. with ``--no-intercept``: a second demo learned without the context fit's intercept
   (:data:`flexauto.pbd.context.INTERCEPT_REG` made huge), and the placement of either
   trajectory on either demo's robot (ranked timing where it applies).

With ``--models`` instead: the scene's task model fitted with and without the intercept, the
reproduced tcp at the grip edges against the event poses and the path to the generating motion
(``tools/make_scenes.py``), for the shipped frames and 24 new situations (no twin runs).

With ``--anatomy RUN_DIR [RUN_DIR ...]`` instead: the placement error of finished runs
(``run.json`` + ``log.npz`` of ``flexauto run``) split into its terms, in mm: the reference
against ``task.toml``'s event at the grasp and the release (the first and last tick the fingers
squeeze, mean finger force > 15 N), the tracking there (measured tcp against the reference),
the cube in the tcp frame after the grasp against where it rested (the grasp's miss across the
fingers stays in the grip; along them the fingers centre it), its motion in the grip until the
release (tcp frame), the cube at the release and what the opening and the drop added (place
frame), and the final error against the cube's rest pose and against its first pose.

Run from the repository root: ``python tools/measure_placement.py [--demo DIR] [--no-intercept]
[--models]`` (about 1-3 min on 2 cores). Placement errors in mm, with the world x / y / z
components.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[1]
SHIFT = 0.0005  # [m] trajectory shift of the sensitivity runs


def _run(cmd: list[str], env: dict[str, str] | None = None) -> None:
    done = subprocess.run(cmd, check=False, capture_output=True, text=True, env=env)
    if done.returncode not in (0, 3):  # 3: a run that failed its task (run.json says why)
        sys.exit(f"{' '.join(cmd[:4])}... exited {done.returncode}: {done.stderr[-2000:]}")


def _cli(*args: str) -> None:
    _run([sys.executable, "-m", "flexauto.cli", *args])


def demo(out: Path, no_intercept: bool = False) -> Path:
    """Run ``flexauto demo --scene pick_place`` into ``out`` (optionally without the context
    intercept, in a child process with the learning cache off); returns the scene folder."""
    if no_intercept:
        code = (
            "import sys, flexauto.pbd.context as c; c.INTERCEPT_REG = 1e12; "
            "from flexauto.cli import main; "
            f"sys.exit(main(['demo', '--scene', 'pick_place', '--out', {str(out)!r}]))"
        )
        _run([sys.executable, "-c", code], env=dict(os.environ, FLEXAUTO_CACHE="off"))
    else:
        _cli("demo", "--scene", "pick_place", "--out", str(out))
    return out / "pick_place"


def grip_edges(traj: dict[str, np.ndarray]) -> tuple[int, int]:
    """Steps where the grip rises above and falls below one half."""
    g = traj["grip"]
    rise = int(np.argmax(g > 0.5))
    return rise, rise + int(np.argmax(g[rise:] < 0.5))


def event_targets(traj: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """World tcp positions of the grip-rise and grip-fall events.  # (3,), (3,)"""
    task = tomllib.loads((ROOT / "scenes" / "pick_place" / "task.toml").read_text())["task"]
    frames = json.loads(str(traj["frames_json"]))["frames"]
    out = {}
    for ev in task["events"]:
        f = frames[ev["frame"]]
        q = np.asarray(f["quaternion"], dtype=float)[[1, 2, 3, 0]]
        out[ev["grip"]] = np.asarray(f["position"]) + Rotation.from_quat(q).apply(
            ev["tcp_position"]
        )
    return out["rise"], out["fall"]


def place(robot: Path, traj: dict[str, np.ndarray], out: Path, timing: str = "task") -> str:
    """Run the twin on ``traj`` and describe the placement."""
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "traj.npz", **traj)
    _cli("run", "--robot", str(robot), "--task", str(out / "traj.npz"), "--scene",
         "pick_place", "--out", str(out / "run"), "--timing", timing, "--quiet")  # fmt: skip
    r = json.loads((out / "run" / "run.json").read_text())
    p = r["placement"]
    e = 1e3 * (np.asarray(p["final_position"]) - np.asarray(p["target_position"]))
    failed = f"; {r['failure']}" if r["failure"] else ""
    return (f"placed {p['position_error_mm']:.3f} mm (x {e[0]:+.3f} y {e[1]:+.3f} "
            f"z {e[2]:+.3f}), task {r['task_duration_s']:.2f} s{failed}")  # fmt: skip


def blend(n: int, rise: int, fall: int) -> np.ndarray:
    """0 up to shortly after the grasp, 1 from shortly before the release (smooth).  # (n,)"""
    a, b = rise + 0.15 * (fall - rise), fall - 0.2 * (fall - rise)
    w = np.clip((np.arange(n) - a) / (b - a), 0.0, 1.0)
    return w * w * (3 - 2 * w)


def model_figures(n_new: int = 24) -> None:
    """Fit the scene's model with and without the intercept; print the reproduced tcp at the
    grip edges (400 steps) against the event poses and the path RMS to the generating motion,
    for the shipped frames and ``n_new`` new situations of the scene's generator."""
    sys.path.insert(0, str(ROOT / "tools"))
    from make_scenes import GRASP, PICK_SHIPPED, PLACE_SHIPPED, pp_motion
    from measure_scene_tube import pick_place_situation

    import flexauto.pbd.context as context
    from flexauto.demos import DemoSet
    from flexauto.pbd.model import TaskModel
    from flexauto.pbd.selection import one_way_distances

    demos = DemoSet.from_folder(ROOT / "scenes" / "pick_place" / "demos")
    s = np.linspace(0.0, 1.0, 400)
    for label, reg in (("with the intercept", context.INTERCEPT_REG), ("without", 1e12)):
        saved, context.INTERCEPT_REG = context.INTERCEPT_REG, reg
        try:
            model = TaskModel.fit(demos)
        finally:
            context.INTERCEPT_REG = saved

        def errors(frames: dict, model: TaskModel = model) -> np.ndarray:
            tr = model.reproduce(frames, samples=400)
            rise, fall = grip_edges({"grip": tr.extras["grip"]})
            out = [
                np.linalg.norm(tr.position[i] - frames[n].translation - frames[n].rotation @ GRASP)
                for i, n in ((rise, "pick"), (fall, "place"))
            ]
            d = one_way_distances(pp_motion(frames["pick"], frames["place"])(s)["position"],
                                  tr.position)  # fmt: skip
            return 1e3 * np.array([*out, np.sqrt(np.mean(d**2))])

        e = errors({"pick": PICK_SHIPPED, "place": PLACE_SHIPPED})
        rng = np.random.default_rng(11)
        E = np.array([errors(pick_place_situation(rng)) for _ in range(n_new)])
        print(f"model {label} (K={model.n_components}): shipped frames grasp {e[0]:.2f}, "
              f"release {e[1]:.2f}, path {e[2]:.2f} mm; {n_new} new situations, median (worst) "
              f"grasp {np.median(E[:, 0]):.2f} ({E[:, 0].max():.2f}), release "
              f"{np.median(E[:, 1]):.2f} ({E[:, 1].max():.2f}), path {np.median(E[:, 2]):.2f} "
              f"({E[:, 2].max():.2f}) mm")  # fmt: skip


def _pose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """4x4 pose of a position and a ``(w, x, y, z)`` quaternion."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.asarray(q, dtype=float)[[1, 2, 3, 0]]).as_matrix()
    T[:3, 3] = p
    return T


def anatomy(run_dir: Path) -> dict[str, np.ndarray]:
    """The placement error's terms of one pick-and-place run (see the module docstring) [mm]."""
    d = np.load(run_dir / "log.npz")
    m = json.loads((run_dir / "run.json").read_text())
    task = tomllib.loads((ROOT / "scenes" / "pick_place" / "task.toml").read_text())["task"]
    ev = {e["frame"]: _pose(e["tcp_position"], e["tcp_quaternion"]) for e in task["events"]}
    fr = {n: _pose(f["position"], f["quaternion"]) for n, f in m["frames"].items()}
    inv = np.linalg.inv
    tcp = [_pose(p, q) for p, q in zip(d["tcp_position"], d["tcp_quaternion"], strict=True)]
    ref = [_pose(p, q) for p, q in zip(d["ref_position"], d["ref_quaternion"], strict=True)]
    cube = [_pose(o[:3], o[3:]) for o in d["object_pose"]]
    squeeze = d["tau"][:, d["arm_index"].size :].mean(axis=1) > 15.0
    kg, kr = int(np.argmax(squeeze)), len(squeeze) - 1 - int(np.argmax(squeeze[::-1]))
    k0 = int(np.argmax(d["ref_index"] >= 0))  # the cube at rest when the task begins
    kgs = min(kg + 100, kr)  # 0.2 s after the grasp: the fingers have centred it
    pick, place = fr["pick"], fr["place"]

    def loc(T: np.ndarray, F: np.ndarray) -> np.ndarray:
        return 1e3 * (inv(F) @ T)[:3, 3]

    rest_in_tcp = inv(ev["pick"]) @ inv(pick) @ cube[k0]
    target = place @ inv(pick) @ cube[k0]
    held_g, held_r = inv(tcp[kgs]) @ cube[kgs], inv(tcp[kr]) @ cube[kr]
    return {
        "reference at the grasp - event (pick frame)": loc(ref[kg], pick) - 1e3 * ev["pick"][:3, 3],
        "tracking at the grasp (pick frame)": loc(tcp[kg], pick) - loc(ref[kg], pick),
        "cube in the tcp after the grasp - rest (tcp frame)": 1e3 * (held_g - rest_in_tcp)[:3, 3],
        "cube moved in the grip until the release (tcp frame)": 1e3 * (held_r - held_g)[:3, 3],
        "reference at the release - event (place frame)": loc(ref[kr], place)
        - 1e3 * ev["place"][:3, 3],
        "tracking at the release (place frame)": loc(tcp[kr], place) - loc(ref[kr], place),
        "cube at the release - target (place frame)": loc(cube[kr], place) - loc(target, place),
        "opening and drop (place frame)": loc(cube[-1], place) - loc(cube[kr], place),
        "final - target (place frame)": loc(cube[-1], place) - loc(target, place),
        "final - first pose carried (place frame)": loc(cube[-1], place)
        - loc(place @ inv(pick) @ cube[0], place),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demo", type=Path, help="a flexauto demo output folder")
    parser.add_argument("--no-intercept", action="store_true", help="also the cross table")
    parser.add_argument("--models", action="store_true", help="only the models' grip edges")
    parser.add_argument("--anatomy", type=Path, nargs="+", help="run folders: the error's terms")
    args = parser.parse_args()
    if args.models:
        model_figures()
        return
    if args.anatomy:
        for run_dir in args.anatomy:
            print(run_dir)
            for what, v in anatomy(run_dir).items():
                print(f"  {what:55s} {np.linalg.norm(v):6.3f}  {np.round(v, 3)}")
        return
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        scene = args.demo / "pick_place" if args.demo else demo(tmp / "demo")
        traj = dict(np.load(scene / "traj.npz"))
        robot = scene / "synthesis" / "best"
        rise, fall = grip_edges(traj)
        grasp, release = event_targets(traj)
        eg, er = traj["position"][rise] - grasp, traj["position"][fall] - release
        print(f"trajectory at the grip edges against task.toml's events: grasp "
              f"{1e3 * np.linalg.norm(eg):.2f} mm {np.round(1e3 * eg, 2)}, release "
              f"{1e3 * np.linalg.norm(er):.2f} mm {np.round(1e3 * er, 2)}")  # fmt: skip
        print(f"as learned, ranked timing: {place(robot, traj, tmp / 'r', 'ranked')}")
        print(f"as learned, its own timing: {place(robot, traj, tmp / 't')}")
        w = blend(len(traj["grip"]), rise, fall)[:, None]
        for part, weight in (("release", w), ("grasp", 1.0 - w)):
            for axis in (0, 1):
                d = np.zeros(3)
                d[axis] = SHIFT
                moved = dict(traj, position=traj["position"] + weight * d)
                print(f"{part} moved {1e3 * SHIFT:+.1f} mm along {'xy'[axis]}: "
                      f"{place(robot, moved, tmp / f'{part}{axis}')}")  # fmt: skip
        ideal = dict(traj, position=traj["position"] - (1.0 - w) * eg - w * er)
        print(f"through both event poses exactly: {place(robot, ideal, tmp / 'ideal')}")
        if args.no_intercept:
            other = demo(tmp / "demo_noint", no_intercept=True)
            trajs = {"learned": traj, "no intercept": dict(np.load(other / "traj.npz"))}
            robots = {"learned's robot": robot, "no intercept's robot": other / "synthesis/best"}
            for rname, rdir in robots.items():
                mods = json.loads((rdir / "assembly.json").read_text())["modules"]
                print(f"{rname}: {','.join(m['name'] for m in mods)}")
                for tname, tr in trajs.items():
                    for timing in ("ranked", "task"):
                        print(
                            f"  trajectory {tname:12s} {timing:6s}: "
                            f"{place(rdir, tr, tmp / f'x{rname}{tname}{timing}', timing)}"
                        )


if __name__ == "__main__":
    main()
