"""What a coarser physics timestep would buy and cost the twin (issue 13's closed loop).

    python benchmarks/bench_twin_timestep.py [--timestep 0.001] [--runs 3] [--robot DIR]

The shipped twin steps MuJoCo at ``PHYSICS_TIMESTEP`` (0.5 ms: 4 steps per 2 ms control
tick). This runs the door (nominal, and with the realistic plant and a force pulse) and the
pick-and-place with ``run_task`` once at the shipped timestep and once at ``--timestep``,
alternating, ``--runs`` times, in one process (the whole twin at the other timestep: the
press calibration's hold too), and prints per case the run figures side by side (tracking
RMS / max, pressing force, placement, peak torque; deterministic, so one run gives them) and
the timing medians (the plant's ``advance`` per tick, the loop's real-time factor on wall
and on the loop thread's CPU) with the ratio and the load. Nothing here changes the shipped
timestep: it measures whether changing it would keep the run figures. ``--robot DIR`` (a
robot folder, e.g. ``best/`` of ``flexauto synthesize --scene door --modules improv_kit``) adds
that robot on the door scene's task at the timing synthesis ranked for it (its
``joint_trajectory.npz``, as ``flexauto run --timing ranked`` runs it), so a robot of another
module set is judged too.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np

import flexauto.assembly.mjcf as mjcf
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.robot_dir import load_robot
from flexauto.backends import ForcePulse, PlantOptions
from flexauto.control import RunOptions, run_task
from flexauto.control.time_law import ranked_time_law
from flexauto.synthesis.task import SynthesisTask

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "tests" / "fixtures" / "control"
DOOR = "base,pb145,link350,pb145,link350,pb115,pen"
PICK = "base,pb145,link350,link350,link350,pb145,link350,pb115,gripper"
PULSE = ForcePulse.along(5.0, start=6.0, duration=0.2, axis=(0, 1, 0))
CASES: dict[str, tuple[str | Path, Any, str, RunOptions]] = {
    "door": (DOOR, FIX / "door_traj.npz", "door", RunOptions()),
    "door realistic + pulse": (DOOR, FIX / "door_traj.npz", "door",
                               RunOptions(plant=PlantOptions.realistic((PULSE,)))),
    "pick_place": (PICK, FIX / "pp_shipped.npz", "pick_place", RunOptions()),
}  # fmt: skip


def ranked_door(folder: Path) -> tuple[dict[str, np.ndarray], str, RunOptions]:
    """The door scene's task (as synthesis reproduces it) and the time law synthesis ranked
    for the robot in ``folder``.

    Raises:
        SystemExit: ``folder`` was not synthesised for this task.
    """
    task = SynthesisTask.from_scene("door")
    law, why = ranked_time_law(folder, task.t, task.position)
    if law is None:
        raise SystemExit(f"--robot {folder}: {why}")
    traj = {"t": task.t, "position": task.position, "quaternion": task.quaternion}
    return traj, "door", RunOptions(time_law=law)


TIMING = (
    ("plant_us_median", "plant advance per tick [us]"),
    ("real_time_factor", "loop real-time factor"),
    ("real_time_factor_cpu", "loop real-time factor, thread CPU"),
)


def figures(metrics: dict[str, Any]) -> dict[str, float]:
    """The run figures that say what the twin shows (not its timing)."""
    out = {
        "tracking rms [mm]": metrics["tracking"]["position_error_mm"]["rms"],
        "tracking max [mm]": metrics["tracking"]["position_error_mm"]["max"],
        "orientation rms [deg]": metrics["tracking"]["orientation_error_deg"]["rms"],
        "peak torque / limit": max(metrics["torque"]["peak_over_limit"]),
        "collision ticks": float(metrics["collision_ticks"]),
    }
    if "contact_force" in metrics:
        cf = metrics["contact_force"]
        out["force mean [N]"], out["force min [N]"] = cf["mean_n"], cf["min_n"]
        out["force max [N]"], out["force within"] = cf["max_n"], cf["fraction_within"]
    if "placement" in metrics:
        out["placement [mm]"] = metrics["placement"]["position_error_mm"]
        out["placement [deg]"] = metrics["placement"]["angle_error_deg"]
    return out


def run(case: str, timestep: float) -> tuple[dict[str, float], dict[str, float]]:
    """One run of ``case`` with the twin built at ``timestep``: figures and timing."""
    robot, traj, scene, opts = CASES[case]
    assembly = load_robot(robot)[0] if isinstance(robot, Path) else Assembly.from_string(robot)
    shipped = mjcf.PHYSICS_TIMESTEP
    mjcf.PHYSICS_TIMESTEP = timestep  # read when each model is compiled
    try:
        result = run_task(assembly, traj, scene=scene, options=opts)
    finally:
        mjcf.PHYSICS_TIMESTEP = shipped
    return figures(result.metrics), result.metrics["timing"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--timestep", type=float, default=0.001)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--robot", type=Path, action="append", default=[],
                    help="a robot folder run on the door task too (repeatable)")  # fmt: skip
    args = ap.parse_args()
    for folder in args.robot:
        name = f"door, {load_robot(folder)[0].sequence} ({folder})"
        CASES[name] = (folder, *ranked_door(folder))
    load0 = os.getloadavg()[0]
    steps = (mjcf.PHYSICS_TIMESTEP, args.timestep)
    for case in CASES:
        figs: dict[float, dict[str, float]] = {}
        timing: dict[float, list[dict[str, float]]] = {ts: [] for ts in steps}
        for k in range(args.runs):
            for ts in steps if k % 2 == 0 else steps[::-1]:
                figs[ts], t = run(case, ts)
                timing[ts].append(t)
        load = f"load {load0:.2f}-{os.getloadavg()[0]:.2f}"
        a, b = steps
        print(f"{case}: physics timestep {a * 1e3:g} ms (shipped) | {b * 1e3:g} ms")
        for key, value in figs[a].items():
            other = figs[b][key]
            print(f"  {key}: {value:.5g} | {other:.5g} | difference {other - value:+.3g}")
        for key, label in TIMING:
            va = float(np.median([t[key] for t in timing[a]]))
            vb = float(np.median([t[key] for t in timing[b]]))
            print(f"  {label}, median of {args.runs}: {va:.1f} | {vb:.1f} | ratio "
                  f"{vb / va:.2f} | {load}")  # fmt: skip


if __name__ == "__main__":
    main()
