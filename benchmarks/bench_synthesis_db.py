"""Synthesis over a real module database: the IMPROV kit (``--modules improv_kit``).

1. Enumeration: complete candidates the rules alone allow (memoised count) against those the
   pruned tree search passes to the expensive stages, for the door (pen) and pick-and-place
   (gripper) tasks over the full kit (target: >= 10x fewer with pruning). With the flat
   bounds only (DOF, reach) the count is exact (memoised); with every cut (rest collision,
   wrist reach, tcp collision too) the walk depends on the module order and the whole kit
   takes hours to walk, so the fraction that survives is measured on ``--samples`` candidates
   drawn uniformly from the rule-allowed ones, each judged by the search's own cuts (95 %
   Wilson interval), with and without the tcp-collision cut (the same samples). On the
   reduced inventory of 4. the count with every cut is exact (walked).
2. Tree walk throughput with every cut: nodes/s and candidates settled/s over ``--walk``
   seconds on the full kit, and the plain rules enumerator (candidates/s) beside it.
3. Door over the full kit "end to end" within ``--budget`` seconds on ``--workers`` cores:
   the pruned stream through the expensive stages (the same ``evaluate_timed`` the pipeline
   runs), stopped at the budget: candidates explored per second, cuts per reason, time per
   stage, candidates settled, and the projected time for the whole kit (target 120 s).
4. Door over a reduced IMPROV inventory (base, PB21-PB23, L1, L2, L4, L3, pen; no two joints
   or two links in a row): ``synthesize`` end to end, median of ``--runs``.

Run: ``python benchmarks/bench_synthesis_db.py [--budget 120] [--workers 2] [--runs 3]
[--walk 10] [--samples 2000]``.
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


def _sample(search: PrunedSearch, rng: np.random.Generator) -> list[int]:
    """One complete candidate drawn uniformly from the rule-allowed ones (type indices)."""
    remaining = list(search.counts)
    start = [k for k, ok in enumerate(search.first) if ok]
    weights = [search._completions(tuple(c - (k == s) for k, c in enumerate(search.counts)),
                                   s, 1) for s in start]  # fmt: skip
    s = start[rng.choice(len(start), p=np.array(weights) / sum(weights))]
    remaining[s] -= 1
    seq = [s]
    while True:
        prev, depth = seq[-1], len(seq)
        options, weights = [], []
        for j, left in enumerate(remaining):
            if left and search._allowed(prev, j, depth):
                rest = tuple(c - (k == j) for k, c in enumerate(remaining))
                if search._is_complete(prev, j):
                    options.append((j, True))
                    weights.append(1)
                below = search._completions(rest, j, depth + 1)
                if below:
                    options.append((j, False))
                    weights.append(below)
        j, stop = options[rng.choice(len(options), p=np.array(weights) / sum(weights))]
        remaining[j] -= 1
        seq.append(j)
        if stop:
            return seq


def _judge(search: PrunedSearch, seq: list[int]) -> str:
    """The first of the search's cuts that eliminates the complete candidate ``seq``."""
    dof = sum(search.dof[k] for k in seq)
    reach = search.length_first[seq[0]] + sum(search.length[k] for k in seq[1:])
    cut = search._bound(dof, reach, search._none)
    if cut:
        return cut
    assert search.rest is not None
    frame, joints, why = search.base_pose, 0, ""
    for pos, k in enumerate(seq):  # one copy of each type in the kit
        search.rest.place(k, 0, pos, frame, joints)
        why = why or (search.rest.collision(k, 0) if pos else "")
        frame, joints = frame @ search.rest.info[k].through, joints + search.rest.info[k].joints
    for k in seq:
        search.rest.park(k, 0)
    if why:
        return "rest collision"
    return search._leaf_cut(seq, dof, reach)[0]  # then wrist reach, tcp collision, as the walk


def _wilson(k: int, n: int) -> tuple[float, float]:
    z = 1.96
    p = k / n
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return mid - half, mid + half


def enumeration(samples: int, runs: int) -> None:
    for name, files, ee in (("door", DOOR, "pen"), ("pick_place", PICK, "gripper")):
        task = SynthesisTask.from_files(*files)
        kit = ModuleSet.load("improv_kit", ee=ee)
        walls = []
        for _ in range(runs):
            t = time.perf_counter()
            flat = PrunedSearch(kit, task)
            rules, bounded = flat.stats.total, flat.count_complete()
            walls.append(time.perf_counter() - t)
        print(f"enumeration {name} over improv_kit: rules alone {rules:,} complete candidates | "
              f"DOF + reach bounds {bounded:,} (exact) | ratio {rules / bounded:.2f}x | "
              f"counted in {np.median(walls):.2f} s median of {runs} | {_load()}")  # fmt: skip
        search = PrunedSearch(kit, task, rest=True, wrist=True, tcp=True)
        rng = np.random.default_rng(14)
        t = time.perf_counter()
        verdicts: dict[str, int] = {}
        for _ in range(samples):
            why = _judge(search, _sample(search, rng)) or "survives"
            verdicts[why] = verdicts.get(why, 0) + 1
        dt = time.perf_counter() - t
        k = verdicts.get("survives", 0)
        before = k + verdicts.get("tcp collision", 0)  # survivors of the earlier cuts
        lo, hi = _wilson(k, samples)
        blo, bhi = _wilson(before, samples)
        assert search.tcp is not None
        print(f"  every cut (DOF, reach, rest collision, wrist reach, tcp collision), {samples:,} "
              f"uniform samples: " + ", ".join(f"{v} {n:,}" for v, n in sorted(verdicts.items()))
              + f" | surviving {k / samples:.3f} (95 % {lo:.3f}-{hi:.3f}), about "
              f"{rules * k / samples:,.0f} complete candidates | ratio {samples / max(k, 1):.1f}x "
              f"fewer (95 % {1 / hi:.1f}-{1 / max(lo, 1e-12):.1f}x; target >= 10x) | without "
              f"the tcp-collision cut {samples / max(before, 1):.1f}x (95 % {1 / bhi:.1f}-"
              f"{1 / max(blo, 1e-12):.1f}x) | {1e3 * dt / samples:.2f} ms per sample, "
              f"{search.tcp.checks:,} tcp-group checks | {_load()}")  # fmt: skip


def walk(seconds: float) -> None:
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    t, m = time.perf_counter(), 0
    for m, _ in enumerate(iter_assemblies(kit), 1):
        if m % 1024 == 0 and time.perf_counter() - t > seconds:
            break
    flat = m / (time.perf_counter() - t)
    for tcp in (True, False):
        search = PrunedSearch(kit, task, rest=True, wrist=True, tcp=tcp)
        t = time.perf_counter()
        for _ in search.stream():
            if time.perf_counter() - t > seconds:
                break
        wall = time.perf_counter() - t
        st = search.stats
        settled = st.done
        hours = st.total / max(settled, 1) * wall / 3600
        which = "every cut" if tcp else "every cut but tcp collision"
        print(f"tree walk with {which}: {st.explored / wall:,.0f} nodes/s, {settled / wall:,.0f} "
              f"candidates settled/s ({st.complete:,} streamed, cuts "
              + ", ".join(f"{k} {v:,}" for k, v in st.cuts.items())
              + f"); the whole kit ({st.total:,}) at that rate: {hours:.1f} h "
              f"(walk order: the first subtrees are not typical) | reference rules enumerator "
              f"{flat:,.0f} candidates/s | {_load()}")  # fmt: skip


def full_kit(budget: float, workers: int) -> None:
    task = SynthesisTask.from_files(*DOOR)
    kit = ModuleSet.load("improv_kit", ee="pen")
    search = PrunedSearch(kit, task, rest=True, wrist=True, tcp=True)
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
            f'library = "{db}"\nrepair_inertia = true\nend_effectors = ["pen"]\n'
            '[tools]\nmount = "eef"\nsize = 1\n'  # the pen fits the size-1 flanges
            "[modules]\nbase = 1\n" + "".join(f"{m} = 1\n" for m in mods) + "[rules]\n"
            'before_eef = ["link"]\nno_adjacent = [["joint", "joint"], ["link", "link"]]\n'
        )
        kit = ModuleSet.load(inv, ee="pen")
        task = SynthesisTask.from_files(*DOOR)
        walls, res, per_stage = [], None, {}
        for _ in range(runs):
            t = time.perf_counter()
            res = synthesize(task, kit, executor=LocalExecutor(workers))
            walls.append(time.perf_counter() - t)
            for stage, (n, sec) in res.stage_times.items():
                per_stage.setdefault(stage, (n, []))[1].append(sec)
        assert res is not None
        for stage, (n, secs) in per_stage.items():
            sec = float(np.median(secs))
            each = f"{1e3 * sec / n:.2f} ms each" if n else "-"
            print(f"  {stage:>18}: {n:>6,} x, {sec:8.2f} s median of {runs}, {each}")
        st = res.search
        bounded = PrunedSearch(kit, task).count_complete()
        wall = float(np.median(walls))
        print(f"door over reduced IMPROV: {st.total} rule candidates, {bounded} after DOF + "
              f"reach, {st.complete} after every cut (exact, walked) | ratio "
              f"{st.total / max(st.complete, 1):.1f}x fewer | cuts "
              + ", ".join(f"{k} {v:,}" for k, v in st.eliminated.items())
              + f" | best {res.best}: {wall:.2f} s median of {runs} | target 120 s | "
              f"ratio {wall / 120:.2f} | {_load()}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--budget", type=float, default=120.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--walk", type=float, default=10.0)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--skip-full", action="store_true")
    args = ap.parse_args()
    enumeration(args.samples, args.runs)
    walk(args.walk)
    reduced(args.runs, args.workers)
    if not args.skip_full:
        full_kit(args.budget, args.workers)


if __name__ == "__main__":
    main()
