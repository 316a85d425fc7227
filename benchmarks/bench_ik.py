"""IK benchmark: median time per successful solve and success rate over 200 random reachable
poses (forward kinematics of uniform random joint positions) on a 6-DOF assembly.

Run: ``python benchmarks/bench_ik.py [--assembly base,pb145,link350,pb145,link350,pb115,pen]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.geometry import SE3
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis import IKSolver, fk_batch
from flexauto.synthesis.candidate import CandidateArm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--assembly", default="base,pb145,link350,pb145,link350,pb115,pen")
    ap.add_argument("--poses", type=int, default=200)
    ap.add_argument("--table", type=int, default=16384)
    ap.add_argument("--starts", type=int, default=16)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    s = ModuleSet.load("lwa4p_paper", ee="pen")
    arm = CandidateArm.build(Assembly.from_string(args.assembly, s.library))
    t0 = time.perf_counter()
    ik = IKSolver(arm, table_size=args.table, max_iter=80)
    build = time.perf_counter() - t0
    rng = np.random.default_rng(args.seed)
    qs = rng.uniform(arm.lower, arm.upper, size=(args.poses, arm.n))
    T = fk_batch(arm, arm.full_path(qs))
    times, cpu, iters, ok = [], [], [], 0
    for k in range(args.poses):
        target = SE3.from_matrix(T[k])
        t, c = time.perf_counter(), time.process_time()
        r = ik.solve_seeded(target, starts=args.starts)
        dt, dc = time.perf_counter() - t, time.process_time() - c
        if r.success:
            ok += 1
            times.append(dt)
            cpu.append(dc)
            iters.append(r.iterations)
    print(f"assembly {args.assembly} ({arm.n} DOF), full 6-D pose, 0.1 mm / 0.1 deg")
    print(f"seed table {args.table} FK samples built in {build * 1e3:.1f} ms")
    print(f"success {ok}/{args.poses} = {100.0 * ok / args.poses:.1f} %")
    print(f"median time per successful solve {np.median(times) * 1e3:.3f} ms "
          f"(mean {np.mean(times) * 1e3:.3f} ms, p90 {np.percentile(times, 90) * 1e3:.3f} ms); "
          f"median LM iterations of the final start {np.median(iters):.0f}")  # fmt: skip
    print(f"median CPU time per successful solve {np.median(cpu) * 1e3:.3f} ms "
          "(process CPU time, which excludes time spent waiting for a core)")  # fmt: skip


if __name__ == "__main__":
    main()
