"""CAN backend speed: lock-step twin real-time factor and real-time cycle statistics.

Runs the 6-DOF door robot (``base,pb145,link350,pb145,link350,pb115,pen``) placed in the
door scene, driven by a joint-space controller (gravity compensation from the pinocchio
model + PD along a sinusoidal joint trajectory; the task controller is not used here), on

1. the MuJoCo plant alone (baseline),
2. the CAN twin in lock-step (every frame through python-can's virtual bus and canopen),
3. the CAN twin in real time (SYNC paced from the monotonic clock, twin on its own thread).

Usage: ``python benchmarks/bench_can.py [--seconds 10] [--realtime-seconds 10]``
"""

from __future__ import annotations

import argparse
import os
import time
import uuid

import numpy as np
import pinocchio as pin

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.pinocchio_model import build_pinocchio
from flexauto.backends.base import Plant
from flexauto.backends.can import CanConfig, CanPlant, make_can_plant
from flexauto.backends.mujoco_plant import MujocoPlant
from flexauto.backends.scene import SceneSetup, build_world

DOOR = "base,pb145,link350,pb145,link350,pb115,pen"
Q0 = np.array([0.0, 0.6, 0.0, 0.9, 0.0, 0.5, 0.0])


def controller(assembly: Assembly, scene: SceneSetup):  # type: ignore[no-untyped-def]
    robot = build_pinocchio(assembly, scene.base_pose)
    data = robot.data()
    active = np.array([not i.joint.passive for i in assembly.joints])
    q0 = Q0.copy()
    q0[-1] = assembly.joints[-1].joint.upper

    def step(t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        q_ref = q0 + 0.15 * np.sin(np.pi * t) * active
        qd_ref = 0.15 * np.pi * np.cos(np.pi * t) * active
        g = pin.computeGeneralizedGravity(robot.model, data, q)
        ff = g + robot.friction(qd_ref, smoothing=0.05)
        return (ff + 300.0 * (q_ref - q) + 30.0 * (qd_ref - qd)) * active

    return step, q0


def run(plant: Plant, step, seconds: float) -> float:  # type: ignore[no-untyped-def]
    """Run the control loop for ``seconds`` of plant time; returns the wall time [s]."""
    n = round(seconds / plant.control_period)
    t0 = time.perf_counter()
    for k in range(n):
        s = plant.read()
        plant.apply(step(k * plant.control_period, s.q, s.qd))
        plant.advance()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="lock-step run length [s]")
    ap.add_argument("--realtime-seconds", type=float, default=10.0, help="real-time run [s]")
    args = ap.parse_args()
    assembly = Assembly.from_string(DOOR)
    scene = SceneSetup.load("door")
    step, q0 = controller(assembly, scene)
    cfg = CanConfig().with_(channel=f"bench-{uuid.uuid4().hex[:6]}")
    print(f"host: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (1 min) at start")

    def twin_plant() -> MujocoPlant:
        return MujocoPlant(build_world(assembly, scene), assembly, q0=q0)

    wall = run(twin_plant(), step, args.seconds)
    print(
        f"MuJoCo plant alone     : {args.seconds:g} s simulated in {wall:.3f} s wall = "
        f"{args.seconds / wall:.1f} x real time"
    )
    plant: CanPlant
    with make_can_plant(assembly, cfg, twin_plant=twin_plant()) as plant:
        wall = run(plant, step, args.seconds)
        st = plant.info()["stats"]
        print(
            f"CAN twin, lock-step    : {args.seconds:g} s simulated in {wall:.3f} s wall = "
            f"{args.seconds / wall:.1f} x real time ({1000 * wall / st['cycles']:.3f} ms "  # type: ignore[index]
            f"per 2 ms cycle, {st['missed_pdos']} missed PDOs)"
        )  # type: ignore[index]
        print(f"  {plant.busload.summary()}")
    cfg = cfg.with_(channel=f"bench-{uuid.uuid4().hex[:6]}")
    with make_can_plant(assembly, cfg, twin_plant=twin_plant(), realtime=True) as plant:
        wall = run(plant, step, args.realtime_seconds)
        st = plant.info()["stats"]
        cycles = st["cycles"]  # type: ignore[index]
        print(
            f"CAN twin, --realtime   : {cycles} cycles in {wall:.3f} s wall; deadline missed "
            f"in {st['deadline_misses']} = {100 * st['deadline_misses'] / cycles:.2f} % of "  # type: ignore[index]
            f"cycles; SYNC period mean {1000 * st['mean_period_s']:.3f} ms, p99 "  # type: ignore[index]
            f"{1000 * st['p99_period_s']:.3f} ms; {st['missed_pdos']} missed PDOs"
        )  # type: ignore[index]


if __name__ == "__main__":
    main()
