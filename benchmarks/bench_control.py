"""Controller and closed-loop speed figures (issue 5). Prints; not a test.

    python benchmarks/bench_control.py

Targets: controller tick (CLIK + passivity-based law, Python) median <= 150 us, p99 <= 400 us
(under 10 % of the 2 ms period); closed loop with the MuJoCo plant >= 10x real time headless.
The door task (pen, contact) runs on base,pb145,link350,pb145,link350,pb115,pen.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.backends import MujocoPlant, PlantOptions, SceneSetup, build_world, plan_contact
from flexauto.backends.collision import CollisionCheck
from flexauto.control import Controller, ControlModel, Gains, RunOptions, TaskReference, run_task
from flexauto.control.planner import plan_start
from flexauto.control.reference import load_traj

ROOT = Path(__file__).resolve().parents[1]
TRAJ = ROOT / "tests" / "fixtures" / "control" / "door_traj.npz"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


def bare_loop() -> tuple[np.ndarray, float, float]:
    """Controller ticks [s] while tracking, and the loop's plant and wall time [s]."""
    assembly = Assembly.from_string(SEQ)
    scene = SceneSetup.load("door")
    world = build_world(assembly, scene)
    data = load_traj(TRAJ)
    contact = plan_contact(world, data["position"], data["quaternion"], 0.01)
    t = data["t"] * 1.5  # re-timed as run_task does for this arm (speed margin)
    ref = TaskReference.from_arrays(t, contact.position, data["quaternion"], 0.002,
                                    {"contact": contact.weight})  # fmt: skip
    arm = ControlModel.from_assembly(assembly, scene.base_pose)
    plan = plan_start(arm, ref, np.zeros(6), Gains(), scene.wrench,
                      CollisionCheck(world, assembly))  # fmt: skip
    ctl = Controller(arm, ref, Gains(), scene.wrench, ik_seed=plan.seed)
    plant = MujocoPlant(world, assembly, PlantOptions())
    ticks = []
    n = 0
    wall0 = time.perf_counter()
    while True:
        s = plant.read()
        c0 = time.perf_counter()
        cmd = ctl.step(s.q, s.qd)
        c1 = time.perf_counter()
        if cmd.phase == 2:
            ticks.append(c1 - c0)
        plant.apply(cmd.tau)
        plant.advance()
        n += 1
        if cmd.ref_index >= len(ref) - 1:
            break
    wall = time.perf_counter() - wall0
    return np.array(ticks), plant.time, wall


def main() -> None:
    ticks, sim, wall = bare_loop()
    print(f"controller tick while tracking (door, {ticks.size} ticks): "
          f"median {np.median(ticks) * 1e6:.0f} us, p99 {np.percentile(ticks, 99) * 1e6:.0f} us "
          f"(targets <= 150 / <= 400 us)")  # fmt: skip
    print(f"closed loop, controller + MuJoCo plant: {sim:.2f} s simulated in {wall:.2f} s wall "
          f"= {sim / wall:.1f}x real time (target >= 10x)")  # fmt: skip
    t0 = time.perf_counter()
    result = run_task(Assembly.from_string(SEQ), TRAJ, scene="door", options=RunOptions())
    total = time.perf_counter() - t0
    m = result.metrics
    print(f"run_task door (set-up, planning, logged loop, metrics): {total:.2f} s wall for "
          f"{m['sim_time_s']:.2f} s simulated; logged loop {m['timing']['real_time_factor']:.1f}x "
          f"real time; tick median {m['timing']['tick_us_median']:.0f} us, p99 "
          f"{m['timing']['tick_us_p99']:.0f} us")  # fmt: skip


if __name__ == "__main__":
    main()
