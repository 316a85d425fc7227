"""Synthesis benchmarks.

1. ``flexauto synthesize --scene door`` and ``--scene pick_place`` end to end, each as a
   fresh process (process start to report), ``--workers 2``: the stage and per-candidate
   times the command prints, and the median wall time against the targets (3 s, 5 s).
   ``--demo`` also times ``flexauto demo --scene all`` (target 30 s).
2. Cheap-filter throughput (rules = streaming enumerator, DOF, reach) on an enlarged module
   set with more than 10 million candidates.

Run: ``python benchmarks/bench_synthesis.py [--skip-e2e] [--skip-cheap] [--demo] [--runs N]
[--limit N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from flexauto.assembly.enumerate import count_assemblies
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis import DofStage, ModuleTable, ReachStage, RulesStage, SynthesisTask

BIG = {"base": 1, "pb145": 5, "pb115": 5, "link350": 9, "pen": 1}


TARGETS = {"door": 3.0, "pick_place": 5.0}  # [s] end to end on 2 cores (issue 13)


def _children_cpu() -> float:
    """CPU time [s] (user + system) of every finished child process so far, workers included
    (the wall time on a loaded machine says little; this does not depend on the load)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def end_to_end(scene: str, runs: int, workers: int) -> None:
    """``flexauto synthesize --scene SCENE`` as a fresh process, ``runs`` times: prints the
    stage and per-candidate times of the last run and one line with the median wall time."""
    walls, cpus, out_text, code = [], [], "", 0
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as out:
            t, c = time.perf_counter(), _children_cpu()
            proc = subprocess.run(
                [sys.executable, "-m", "flexauto.cli", "synthesize", "--scene", scene,
                 "--out", out, "--workers", str(workers)],
                capture_output=True, text=True, check=False,
            )  # fmt: skip
            walls.append(time.perf_counter() - t)
            cpus.append(_children_cpu() - c)
        out_text, code = proc.stdout.strip(), proc.returncode
    timing = [ln for ln in out_text.splitlines() if " x, " in ln or ln.startswith("funnel")]
    print("\n".join(timing))
    wall, target = float(np.median(walls)), TARGETS.get(scene, float("nan"))
    print(f"synthesis {scene} end to end ({workers} workers, median of {runs}): {wall:.2f} s | "
          f"target {target:.1f} s | ratio {wall / target:.2f}x | CPU {np.median(cpus):.2f} s "
          f"(all processes) | exit code {code} | load {os.getloadavg()[0]:.2f}")  # fmt: skip


def demo(runs: int) -> None:
    """``flexauto demo --scene all`` (the whole chain on both scenes), median wall time."""
    walls, cpus = [], []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as out:
            t, c = time.perf_counter(), _children_cpu()
            proc = subprocess.run(
                [sys.executable, "-m", "flexauto.cli", "demo", "--scene", "all", "--out", out],
                capture_output=True, text=True, check=False,
            )  # fmt: skip
            walls.append(time.perf_counter() - t)
            cpus.append(_children_cpu() - c)
    wall = float(np.median(walls))
    print(
        f"flexauto demo --scene all (median of {runs}): {wall:.2f} s | target 30 s | ratio "
        f"{wall / 30.0:.2f}x | CPU {np.median(cpus):.2f} s (all processes) | exit code "
        f"{proc.returncode} | load {os.getloadavg()[0]:.2f}"
    )


def cheap_filters(limit: int | None) -> None:
    base = ModuleSet.load("lwa4p_paper", ee="pen")
    big = dataclasses.replace(base, counts=dict(BIG), name="lwa4p_big")
    n_total = count_assemblies(big)
    task = SynthesisTask.from_files(
        os.path.join(os.path.dirname(__file__), "..", "scenes", "door", "ground_truth.npz"),
        os.path.join(os.path.dirname(__file__), "..", "scenes", "door", "task.toml"),
    )
    table = ModuleTable.of(big)
    dof, reach = DofStage(table, task), ReachStage(table, task)
    n = passed = 0
    t = time.perf_counter()
    for names in RulesStage(big).stream():
        n += 1
        if not dof.reason(names) and not reach.reason(names):
            passed += 1
        if limit is not None and n >= limit:
            break
    dt = time.perf_counter() - t
    print(f"module set {BIG}: {n_total:,} candidates under the rules")
    print(f"cheap filters (enumerate + DOF + reach): {n:,} candidates in {dt:.2f} s = "
          f"{n / dt:,.0f} candidates/s, {passed:,} survive")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--skip-e2e", action="store_true")
    ap.add_argument("--skip-cheap", action="store_true")
    ap.add_argument("--demo", action="store_true", help="also time `flexauto demo --scene all`")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="stop the stream after N candidates")
    args = ap.parse_args()
    if not args.skip_e2e:
        for scene in ("door", "pick_place"):
            end_to_end(scene, args.runs, args.workers)
    if args.demo:
        demo(args.runs)
    if not args.skip_cheap:
        cheap_filters(args.limit)


if __name__ == "__main__":
    main()
