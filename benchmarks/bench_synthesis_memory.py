"""Memory a synthesis holds as feasible candidates come back (issue 14: candidates stream).

``N`` feasible candidates, each with the arrays a real one carries (time-scaled trajectory
1500 x 7, joint path, samples), are settled into the pipeline's running state
(``_SynthesisRun.settle``: the bounded ranking, the best ``keep`` kept with their arrays).
The reference, measured in the same run, is what an unbounded pipeline holds: every feasible
candidate without its arrays, ranked at the end (the pipeline before 5c29780 held that too,
and re-ranked the kept ones on every feasible candidate). Printed per ``N``: memory held after the
last one (``tracemalloc``) and wall time, median of ``--runs``, the load beside them, and the
ratio on one line.

Run: ``python benchmarks/bench_synthesis_memory.py [--runs 3] [--listed 1000]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from flexauto.synthesis.candidate import Candidate
from flexauto.synthesis.pipeline import _SynthesisRun
from flexauto.synthesis.rank import rank

ARRAYS = {"t": np.zeros(1500), "q": np.zeros((1500, 7)), "qd": np.zeros((1500, 7))}


def _candidates(n: int) -> list[Candidate]:
    rng = np.random.default_rng(1)
    return [
        Candidate(("1", str(21 + i % 4), f"L{i}", "12", "pen"), np.zeros((20, 7)),
                  np.zeros((200, 7)), ARRAYS, {"duration": float(d), "energy": 1.0})
        for i, d in enumerate(rng.uniform(3.0, 8.0, n))
    ]  # fmt: skip


def streamed(cands: list[Candidate], listed: int) -> object:
    run = _SynthesisRun(None, None, None, "time", listed, 3, None, {}, 0.0, None)  # type: ignore[arg-type]
    for c in cands:
        run.settle(c)
    return run


def keep_all(cands: list[Candidate], listed: int) -> object:
    """Every feasible candidate kept (arrays dropped), ranked at the end."""
    held = [replace(c, q_samples=None, q_path=None, trajectory=None) for c in cands]
    return held, rank(held, "time", None)  # type: ignore[arg-type]


def measure(
    fn: Callable[[list[Candidate], int], object], n: int, listed: int
) -> tuple[float, float]:
    cands = _candidates(n)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    kept = fn(cands, listed)
    wall = time.perf_counter() - t0
    held = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    del kept
    return held / 1e6, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--listed", type=int, default=1000, help="max_listed of the streamed run")
    args = ap.parse_args()
    for n in (1000, 4000, 16000):
        rows = {}
        for label, fn in (("streamed", streamed), ("keep-all", keep_all)):
            got = [measure(fn, n, args.listed) for _ in range(args.runs)]
            rows[label] = (statistics.median(g[0] for g in got),
                           statistics.median(g[1] for g in got))  # fmt: skip
        (ms, ts), (mr, tr) = rows["streamed"], rows["keep-all"]
        print(f"{n:6d} feasible (max_listed {args.listed}): streamed {ms:6.2f} MB {ts:5.2f} s | "
              f"keep-all {mr:6.2f} MB {tr:5.2f} s | memory ratio {mr / ms:5.1f}x | "
              f"load {os.getloadavg()[0]:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
