"""Foundation speed figures (issue 2). Prints medians; not a test.

    python benchmarks/bench_assembly.py

Targets: assemble + compile one lwa4p_paper assembly <= 10 ms; tcp FK (pinocchio) <= 5 us;
MuJoCo mj_kinematics + collision <= 15 us; enumeration of a larger set >= 100,000
assemblies/s in constant memory.
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import count_assemblies, iter_assemblies
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.assembly.pinocchio_model import build_pinocchio
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet

PAPER = "base,pb145,link350,pb145,link350,pb115,pen"


def _median_us(fn, repeat: int, inner: int = 1) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times.append((time.perf_counter() - t0) / inner)
    return float(np.median(times) * 1e6)


def main() -> None:
    library = ModuleLibrary.from_folder()
    assembly = Assembly.from_string(PAPER, library)
    build_mjmodel(assembly)  # warm the fragment cache, as in synthesis
    t_build = _median_us(lambda: build_mjmodel(Assembly.from_string(PAPER, library)), 50)
    print(f"assemble + compile ({PAPER}): median {t_build / 1e3:.2f} ms   (target <= 10 ms)")

    robot = build_pinocchio(assembly)
    model, data = robot.model, robot.data()
    qs = np.random.default_rng(0).uniform(-2.5, 2.5, (1000, model.nq))
    it = iter(range(10**9))

    def fk() -> None:
        q = qs[next(it) % 1000]
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, robot.tcp_frame)

    print(f"tcp FK, pinocchio: median {_median_us(fk, 200, 100):.2f} us   (target <= 5 us)")

    mj = build_mjmodel(assembly)
    mjd = mujoco.MjData(mj)

    def kin_collide() -> None:
        mjd.qpos[:] = qs[next(it) % 1000]
        mujoco.mj_kinematics(mj, mjd)
        mujoco.mj_collision(mj, mjd)

    print(
        f"mj_kinematics + mj_collision: median {_median_us(kin_collide, 200, 100):.2f} us   "
        "(target <= 15 us)"
    )

    rules = ModuleSet.load("lwa4p_paper", library).rules
    for label, counts in (
        (
            "4 joint modules, 8 links, 2 end-effectors",
            {"base": 1, "pb145": 2, "pb115": 2, "link350": 8, "pen": 1, "gripper": 1},
        ),
        (
            "6 joint modules, 12 links, 2 end-effectors",
            {"base": 1, "pb145": 3, "pb115": 3, "link350": 12, "pen": 1, "gripper": 1},
        ),
    ):
        big = ModuleSet("bench", counts, library, rules, None, Path("bench"))
        total = count_assemblies(big)
        rates = []
        for _ in range(5):
            t0 = time.perf_counter()
            n = sum(1 for _ in iter_assemblies(big))
            rates.append(n / (time.perf_counter() - t0))
        assert n == total
        tracemalloc.start()
        for _ in iter_assemblies(big):
            pass
        peak = tracemalloc.get_traced_memory()[1] / 1024
        tracemalloc.stop()
        listed = total * (56 + 8 * sum(counts.values()) // 2) / 1024  # what a list would hold
        print(
            f"enumeration ({label}): {total:,} assemblies, median {np.median(rates):,.0f} /s "
            f"(target >= 100,000 /s); streaming peak memory {peak:.0f} KiB "
            f"(a list would hold ~{listed:,.0f} KiB)"
        )


if __name__ == "__main__":
    main()
