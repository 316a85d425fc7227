"""How far a run's joint path leaves the joint path synthesis ranked, joint by joint.

The controller tracks the tcp (CLIK); on an arm with more joints than the task has degrees
of freedom (a 5-DOF task, free tool-axis rotation, on a 6-joint arm; the IMPROV kit's
8-joint arms) the null space is only damped, not tied to the ranked joint path, so the run
may move the arm along its self-motion away from what the stages checked and timed. This
ranks the robot in the scene now (the stages ``flexauto run --scene`` runs), runs that law
on the MuJoCo twin and prints, per arm joint: the largest and RMS difference between the
run's and the ranked joint path at the same task time, the largest ``|q̇| / limit`` of each
and the largest ``|τ| / τ_peak`` of the run and of the ranked dynamics; then every joint's
ticks at its torque limit while tracking, with the reference's contact weight then (a
pressing release shows as the weight ramping to 0). Run from the repository root::

    python tools/measure_ranked_path.py --sequence 1,21,4,22,5,23,6,29,15,7,101,pen \\
        --modules improv_kit --scene door --task tests/fixtures/control/door_traj.npz

(or ``--robot DIR`` for a robot folder). Measured 2026-12-15 (load 4-8): that door arm
strayed up to 19.9 deg from the ranked path (m3_22_joint_2; RMS 6.7 deg; m5_23_joint_1 at 0.52
of its speed limit where the ranked path needs 0.29) because the fused tracking tick dropped
eq. (1)'s null-space damping; with it (c736f36) at most 1.28 deg (RMS 0.64), every joint's
speed within 0.02 of the ranked ratio. Its torques still clip for 16-26 ticks at the pressing
release (the contact weight ramps 1 -> 0 while the measured force is 20 -> 10 N; ranked <=
0.87 of the peak). The paper kit's 6-joint door best (``--robot`` of ``flexauto synthesize
--scene door``) strays at most 2.4 deg, its tool-axis joint m5_j2 turning at 0.30 of its
limit where the ranked path holds it.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from flexauto.assembly.robot_dir import load_robot
from flexauto.backends.scene import find_scene
from flexauto.cli import main
from flexauto.control.run import RunOptions, run_task
from flexauto.synthesis.candidate import Elimination
from flexauto.synthesis.closed_loop import ranked_law
from flexauto.synthesis.pipeline import EvalContext, evaluate
from flexauto.synthesis.task import SynthesisTask


def _robot(args: argparse.Namespace, scratch: Path) -> Path:
    if args.robot is not None:
        return Path(args.robot)
    out = scratch / "robot"
    argv = ["assemble", "--modules", args.modules, "--sequence", args.sequence, "--out", str(out)]
    if main(argv) != 0:
        raise SystemExit(f"cannot assemble {args.sequence!r} from {args.modules!r}")
    return out


def measure(robot: Path, scene: Path, traj: Path) -> None:
    """Rank ``robot`` on ``traj`` in ``scene``, run it and print the comparison."""
    assembly, library = load_robot(robot)
    task = SynthesisTask.from_files(traj, scene / "task.toml")
    ranked = evaluate(EvalContext(task, str(library.root), bool(library.repairs)), assembly.names)
    if isinstance(ranked, Elimination):
        raise SystemExit(f"the {ranked.stage} stage eliminates it: {ranked.reason}")
    assert ranked.trajectory is not None
    law = ranked_law(ranked.trajectory, task)
    run = run_task(assembly, traj, scene, RunOptions(time_law=law))
    log = run.log
    arm = log["arm_index"]  # (n,)
    tracking = log["phase"] == 2  # (T,)
    at = log["ref_index"][tracking] * float(np.median(np.diff(log["t"])))  # task time [s]
    q_ranked = np.stack([np.interp(at, law.t, law.q[:, j]) for j in arm], axis=1)  # (K, n)
    dq = np.degrees(np.abs(log["q"][tracking][:, arm] - q_ranked))  # (K, n)
    joints = [j for n in assembly.names for j in library[n].joints if not j.passive][: arm.size]
    speed = np.array([j.velocity for j in joints])
    peak = np.array([j.peak_torque for j in joints])
    tau = np.abs(log["tau"][:, arm]) / peak  # (T, n)
    tau_ranked = np.abs(np.asarray(ranked.trajectory["tau"])[:, arm]).max(axis=0) / peak
    qd_run = np.abs(log["qd"][tracking][:, arm]).max(axis=0) / speed
    qd_ranked = np.abs(np.gradient(q_ranked, at, axis=0)).max(axis=0) / speed
    tl = run.metrics["time_law"]
    print(f"{assembly.sequence}: ranked {law.duration:.3f} s, from the ranked start "
          f"{tl['from_ranked_start']}, failure {run.failure!r}, tcp RMS "
          f"{run.metrics['tracking']['position_error_mm']['rms']:.3f} mm")  # fmt: skip
    print(f"{'joint':18s}{'max dq':>9s}{'rms dq':>9s}{'qd run':>9s}{'ranked':>9s}"
          f"{'tau run':>9s}{'ranked':>9s}   [deg, |qd|/limit, |tau|/peak]")  # fmt: skip
    names = [str(n) for n in log["joint_names"][arm]]
    for j, name in enumerate(names):
        print(f"{name:18s}{dq[:, j].max():9.2f}{np.sqrt((dq[:, j] ** 2).mean()):9.2f}"
              f"{qd_run[j]:9.3f}{qd_ranked[j]:9.3f}{tau[tracking, j].max():9.3f}"
              f"{tau_ranked[j]:9.3f}")  # fmt: skip
    t, weight = log["t"], log["contact"]
    for j, name in enumerate(names):
        k = np.flatnonzero((tau[:, j] >= 0.999) & tracking)
        if k.size:
            print(
                f"{name}: {k.size} ticks at its torque limit while tracking, t={t[k[0]]:.3f}"
                f"..{t[k[-1]]:.3f} s, contact weight {weight[k[0]]:.2f}..{weight[k[-1]]:.2f}"
            )
    print(f"load {os.getloadavg()[0]:.1f}")


def _main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    who = ap.add_mutually_exclusive_group(required=True)
    who.add_argument("--robot", help="robot folder")
    who.add_argument("--sequence", help="assembly string over --modules")
    ap.add_argument("--modules", default="improv_kit", help="module set (with --sequence)")
    ap.add_argument("--scene", required=True, help="scene name or folder (its task.toml)")
    ap.add_argument("--task", required=True, type=Path, help="traj.npz")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        measure(_robot(args, Path(scratch)), find_scene(args.scene), args.task)


if __name__ == "__main__":
    _main()
