"""``flexauto demo``: the chain on the shipped defaults, headless, with a summary."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import count_assemblies, raw_orderings
from flexauto.assembly.export import write_robot_dir
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.assembly.pinocchio_model import build_pinocchio
from flexauto.assembly.robot_dir import write_atomic
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet

__all__ = ["register"]

PAPER_ROBOT = "base,pb145,link350,pb145,link350,pb115,pen"


def hold_pose(assembly: Assembly, seconds: float = 2.0) -> dict[str, float]:
    """Simulate ``assembly`` in MuJoCo holding a bent pose with pinocchio's gravity
    torques as feed-forward plus a joint PD; returns tcp drift [mm] and real-time factor."""
    model = build_mjmodel(assembly)
    robot = build_pinocchio(assembly)
    data = mujoco.MjData(model)
    q0 = np.zeros(model.nq)
    arm = [i for i, info in enumerate(assembly.joints) if not info.joint.passive]
    q0[arm] = np.resize([0.3, 0.6, -0.4, 0.8, 0.2, 0.5], len(arm))
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    start = data.site("tcp").xpos.copy()
    pdata = robot.data()
    act = [model.actuator(i).trnid[0] for i in range(model.nu)]
    steps = int(seconds / model.opt.timestep)
    t0 = time.perf_counter()
    worst = 0.0
    for _ in range(steps):
        g = pin.computeGeneralizedGravity(robot.model, pdata, data.qpos)
        tau = g + 200.0 * (q0 - data.qpos) - 20.0 * data.qvel
        data.ctrl[:] = tau[act]
        mujoco.mj_step(model, data)
        worst = max(worst, float(np.linalg.norm(data.site("tcp").xpos - start)))
    wall = time.perf_counter() - t0
    return {"tcp_drift_max_mm": worst * 1e3, "real_time_factor": seconds / wall}


def _demo(args: argparse.Namespace) -> int:
    out: Path = args.out
    library = ModuleLibrary.from_folder()
    summary: dict[str, object] = {}
    for ee in ("pen", "gripper"):
        module_set = ModuleSet.load("lwa4p_paper", library, ee=ee)
        summary[f"assemblies_{ee}"] = count_assemblies(module_set)
        summary["raw_orderings"] = raw_orderings(module_set)
    print(
        f"[1/3] lwa4p_paper: {summary['raw_orderings']:,} raw orderings, "
        f"{summary['assemblies_pen']} assemblies with the pen, "
        f"{summary['assemblies_gripper']} with the gripper"
    )
    assembly = Assembly.from_string(PAPER_ROBOT, library)
    files = write_robot_dir(assembly, library, out / "robot")
    print(
        f"[2/3] assembled {assembly.sequence}: {assembly.dof} DOF, {assembly.mass:.2f} kg, "
        f"reach {assembly.reach:.3f} m -> {files['mjcf'].parent}"
    )
    sim = hold_pose(assembly)
    summary.update(sequence=assembly.sequence, dof=assembly.dof, mass=assembly.mass, **sim)
    print(
        f"[3/3] MuJoCo, 2 s holding a pose with pinocchio gravity feed-forward: tcp drift "
        f"{sim['tcp_drift_max_mm']:.3f} mm, {sim['real_time_factor']:.1f}x real time"
    )
    write_atomic(out / "summary.json", json.dumps(summary, indent=2))
    print(f"summary: {out / 'summary.json'}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``demo``."""
    p = sub.add_parser("demo", help="run the chain on the shipped defaults and print a summary")
    p.add_argument("--out", type=Path, default=Path("flexauto-demo"), help="output folder")
    p.add_argument("--scene", default="all", choices=["door", "pick_place", "all"])
    p.set_defaults(func=_demo)
