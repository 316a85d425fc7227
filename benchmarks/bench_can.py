"""CAN backend speed on the 6-DOF door task (``base,pb145,link350,pb145,link350,pb115,pen``).

The door task of ``tests/fixtures/control/door_traj.npz`` is run with the generated
controller (``flexauto.control.run_task``) on

1. the MuJoCo plant (baseline),
2. the CAN twin in lock-step (every frame through python-can's virtual bus and canopen),
3. the CAN twin in real time (SYNC paced from the monotonic clock, the twin on its own
   thread): the fraction of 2 ms cycles that miss their deadline and the p99 SYNC period.

The host is shared: the load average is printed with the figures.

Usage: ``python benchmarks/bench_can.py [--no-realtime]``
"""

from __future__ import annotations

import argparse
import os
import time
import uuid
from pathlib import Path

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.backends.base import Plant
from flexauto.backends.can import CanConfig, CanFault, CanPlant, can_plant_factory
from flexauto.backends.mujoco_plant import PlantOptions
from flexauto.control import RunOptions, run_task

REPO = Path(__file__).resolve().parents[1]
TRAJ = REPO / "tests" / "fixtures" / "control" / "door_traj.npz"
DOOR = "base,pb145,link350,pb145,link350,pb115,pen"


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} CPUs"


def _run(assembly: Assembly, factory=None) -> tuple[dict, float]:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    result = run_task(assembly, TRAJ, scene="door", options=RunOptions(plant_factory=factory))
    return result.metrics, time.perf_counter() - t0


def _capturing(factory, plants: list[CanPlant]):  # type: ignore[no-untyped-def]
    def make(world: mujoco.MjModel, a: Assembly, o: PlantOptions, q0: np.ndarray) -> Plant:
        plant = factory(world, a, o, q0)
        plants.append(plant)
        return plant

    return make


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--no-realtime", action="store_true", help="skip the real-time run")
    args = ap.parse_args()
    assembly = Assembly.from_string(DOOR)
    cfg = CanConfig.load(REPO / "configs" / "can_twin.toml")
    print(f"host: {_load()}")
    m, wall = _run(assembly)
    sim = m["sim_time_s"]
    print(
        f"MuJoCo plant       : door task {sim:.2f} s in {wall:.2f} s wall (setup included); "
        f"loop {m['timing']['real_time_factor']:.2f} x real time; tracking RMS "
        f"{m['tracking']['position_error_mm']['rms']:.4f} mm"
    )
    plants: list[CanPlant] = []
    factory = can_plant_factory(cfg.with_(channel=f"bench-{uuid.uuid4().hex[:6]}"))
    m, wall = _run(assembly, _capturing(factory, plants))
    st = plants[-1].info()["stats"]
    print(
        f"CAN twin lock-step : door task {sim:.2f} s in {wall:.2f} s wall (setup included); "
        f"loop {m['timing']['real_time_factor']:.2f} x real time; tracking RMS "
        f"{m['tracking']['position_error_mm']['rms']:.4f} mm; {st['cycles']} cycles, "  # type: ignore[index]
        f"{st['missed_pdos']} missed PDOs"
    )  # type: ignore[index]
    print(f"  {plants[-1].busload.summary()}")
    if not args.no_realtime:
        factory = can_plant_factory(
            cfg.with_(channel=f"bench-{uuid.uuid4().hex[:6]}"), realtime=True
        )
        print(f"host: {_load()} before the real-time run")
        try:
            m, wall = _run(assembly, _capturing(factory, plants))
        except CanFault as fault:
            m, wall = {"fault": str(fault)}, float("nan")
        st = plants[-1].cyclic.stats()
        cycles = st["cycles"]  # type: ignore[index]
        print(
            f"CAN twin --realtime: door task {sim:.2f} s in {wall:.2f} s wall; {cycles} cycles, "
            f"deadline missed in {st['deadline_misses']} = "  # type: ignore[index]
            f"{100 * st['deadline_misses'] / cycles:.2f} %; SYNC period mean "  # type: ignore[index]
            f"{1000 * st['mean_period_s']:.3f} ms, p99 {1000 * st['p99_period_s']:.3f} ms; "  # type: ignore[index]
            f"{st['missed_pdos']} missed PDOs; fault {m['fault']!r}"
        )  # type: ignore[index]
        print(f"host: {_load()} after")


if __name__ == "__main__":
    main()
