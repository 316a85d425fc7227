"""Synthesis over a real module database: the IMPROV kit (``--modules improv_kit``).

1. Enumeration: complete candidates the rules alone allow (memoised count) against those the
   pruned tree search passes to the expensive stages (memoised count of the same walk), for
   the door (pen) and pick-and-place (gripper) tasks over the full kit; both counts and the
   ratio on one line (target: >= 10x fewer with pruning).
2. Tree walk throughput: pruned search nodes/s against the plain rules enumerator
   (candidates/s), each for ``--walk`` seconds, on the full kit.
3. Door over the full kit "end to end" within ``--budget`` seconds on ``--workers`` cores:
   the pruned stream through the expensive stages (the same ``evaluate_timed`` the pipeline
   runs), stopped at the budget: candidates explored per second, cuts per reason, time per
   stage, candidates settled, and the projected time for the whole kit (target 120 s).
4. Door over a reduced IMPROV inventory (base, PB21-PB23, L1, L2, L4, L3, pen; no two joints
   or two links in a row): ``synthesize`` end to end, median of ``--runs``.

Run: ``python benchmarks/bench_synthesis_db.py [--budget 120] [--workers 2] [--runs 3]
[--walk 10]``.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from flexauto.assembly.enumerate import iter_assemblies
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.executor import LocalExecutor
from flexauto.synthesis.pipeline import EvalContext, evaluate_timed, synthesize
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask, scenes_dir

FIX = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "control"
DOOR = (FIX / "door_traj.npz", scenes_dir() / "door" / "task.toml")
PICK = (FIX / "pp_shipped.npz", scenes_dir() / "pick_place" / "task.toml")


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


def enumeration() -> None:
    for name, files, ee in (("door", DOOR, "pen"), ("pick_place", PICK, "gripper")):
        task = SynthesisTask.from_files(*files)
        kit = ModuleSet.load("improv_kit", ee=ee)
        t = time.perf_counter()
        search = PrunedSearch(kit, task)
        rules, pruned = search.stats.total, search.count_complete()
        dt = time.perf_counter() - t
        print(f"enumeration {name} over improv_kit: rules alone {rules:,} complete candidates | "
              f"pruned {pruned:,} | ratio {rules / pruned:.2f}x fewer (target >= 10x) | "
              f"counted in {dt:.2f} s | {_load()}")  # fmt: skip


def walk(seconds: float) -> None:
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    search = PrunedSearch(kit, task)
    t = time.perf_counter()
    for n, _ in enumerate(search.stream(), 1):
        if n % 1024 == 0 and time.perf_counter() - t > seconds:
            break
    tree = search.stats.explored / (time.perf_counter() - t)
    t, m = time.perf_counter(), 0
    for m, _ in enumerate(iter_assemblies(kit), 1):
        if m % 1024 == 0 and time.perf_counter() - t > seconds:
            break
    flat = m / (time.perf_counter() - t)
    print(f"tree walk: {tree:,.0f} nodes/s ({search.stats.complete:,} complete in "
          f"{seconds:.0f} s) | reference rules enumerator {flat:,.0f} candidates/s | "
          f"ratio {tree / flat:.2f} | {_load()}")  # fmt: skip


def full_kit(budget: float, workers: int) -> None:
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    search = PrunedSearch(kit, task)
    ctx = EvalContext(task, str(kit.library.root), bool(kit.library.repairs))
    times: dict[str, list[float]] = {}
    outcomes: dict[str, int] = {}
    t0 = time.perf_counter()
    stop = False

    def stream():  # type: ignore[no-untyped-def]
        for names in search.stream():
            if stop:
                return
            yield names

    done = 0
    for res, spent in LocalExecutor(workers).map(evaluate_timed, ctx, stream()):
        done += 1
        key = getattr(res, "stage", "feasible")
        outcomes[key] = outcomes.get(key, 0) + 1
        for s, sec in spent.items():
            times.setdefault(s, [0, 0.0])
            times[s][0] += 1
            times[s][1] += sec
        if time.perf_counter() - t0 > budget:
            stop = True
    wall = time.perf_counter() - t0
    st = search.stats
    settled = done + sum(st.eliminated.values())
    projected = wall * st.total / max(settled, 1)
    print(f"door over improv_kit, {workers} workers, stopped at {wall:.1f} s: explored "
          f"{st.explored:,} nodes ({st.explored / wall:,.0f}/s), {done:,} complete candidates "
          f"evaluated ({done / wall:.2f}/s), settled {settled:,} of {st.total:,}")  # fmt: skip
    print("  cuts: " + ", ".join(f"{k} {v:,}" for k, v in st.cuts.items()))
    print("  outcomes: " + ", ".join(f"{k} {v:,}" for k, v in sorted(outcomes.items())))
    for s, (n, sec) in times.items():
        print(f"  {s:>18}: {int(n):>6,} x, {sec:8.2f} s CPU, {1e3 * sec / n:9.2f} ms each")
    print(f"door over improv_kit end to end: projected {projected / 3600:.1f} h for the whole "
          f"kit | target 120 s | ratio {projected / 120:.0f}x | {_load()}")  # fmt: skip


def reduced(runs: int, workers: int) -> None:
    db = Path(__file__).resolve().parents[2] / "shared" / "data" / "timor_improv" / "modules.json"
    with tempfile.TemporaryDirectory() as tmp:
        inv = Path(tmp) / "improv_reduced.toml"
        mods = ["PB21", "PB22", "PB23", "L1", "L4", "L2", "L3"]
        inv.write_text(
            f'library = "{db}"\nrepair_inertia = true\nend_effectors = ["pen"]\n[tools]\n'
            "[modules]\nbase = 1\n" + "".join(f"{m} = 1\n" for m in mods) + "[rules]\n"
            'before_eef = ["link"]\nno_adjacent = [["joint", "joint"], ["link", "link"]]\n'
        )
        kit = ModuleSet.load(inv, ee="pen")
        task = SynthesisTask.from_files(*DOOR)
        walls, res = [], None
        for _ in range(runs):
            t = time.perf_counter()
            res = synthesize(task, kit, executor=LocalExecutor(workers))
            walls.append(time.perf_counter() - t)
        assert res is not None
        for s, (n, sec) in res.stage_times.items():
            each = f"{1e3 * sec / n:.2f} ms each" if n else "-"
            print(f"  {s:>18}: {n:>6,} x, {sec:8.2f} s, {each}")
        st = res.search
        wall = float(np.median(walls))
        print(f"door over reduced IMPROV ({st.total} rule candidates, {st.complete} complete "
              f"after pruning, best {res.best}): {wall:.2f} s median of {runs} | "
              f"{st.explored / wall:,.0f} nodes/s | target 120 s | ratio {wall / 120:.2f} | "
              f"{_load()}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--budget", type=float, default=120.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--walk", type=float, default=10.0)
    ap.add_argument("--skip-full", action="store_true")
    args = ap.parse_args()
    enumeration()
    walk(args.walk)
    reduced(args.runs, args.workers)
    if not args.skip_full:
        full_kit(args.budget, args.workers)


if __name__ == "__main__":
    main()
