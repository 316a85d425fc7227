"""Synthesis benchmarks.

1. ``flexauto synthesize --scene door`` end to end, as a fresh process (process start to
   report), with the default executor (a pool over all cores).
2. Cheap-filter throughput (rules = streaming enumerator, DOF, reach) on an enlarged module
   set with more than 10 million candidates.

Run: ``python benchmarks/bench_synthesis.py [--skip-e2e] [--skip-cheap] [--limit N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time

from flexauto.assembly.enumerate import count_assemblies
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis import DofStage, ModuleTable, ReachStage, RulesStage, SynthesisTask

BIG = {"base": 1, "pb145": 5, "pb115": 5, "link350": 9, "pen": 1}


def end_to_end() -> None:
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "flexauto.cli", "synthesize", "--scene", "door", "--out", out,
             "--quiet"], capture_output=True, text=True, check=False,
        )  # fmt: skip
        dt = time.perf_counter() - t
    print(proc.stdout.strip())
    print(f"end to end `flexauto synthesize --scene door` ({os.cpu_count()} cores): {dt:.2f} s, "
          f"exit code {proc.returncode}")  # fmt: skip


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
    ap.add_argument("--limit", type=int, default=None, help="stop the stream after N candidates")
    args = ap.parse_args()
    if not args.skip_e2e:
        end_to_end()
    if not args.skip_cheap:
        cheap_filters(args.limit)


if __name__ == "__main__":
    main()
