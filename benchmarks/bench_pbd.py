"""Speed of the trajectory generator (issue 3): learn, reproduce, and EM against ``gmr``.

Run from the repository root: ``python benchmarks/bench_pbd.py [--repeat N]``. Prints
medians of wall-clock times on this machine; the targets are ``learn`` <= 1 s on the
pick-and-place set (9 demonstrations, 2 frames, 7-D pose + grip), ``reproduce`` with 200 steps
<= 20 ms, ``learn`` with leave-one-demonstration-out (the per-demonstration errors it prints)
<= 10 s on 2 cores (issue 10), and a fit no more than 2x slower than the ``gmr`` package
fitting the same number of Gaussians to the same data treated as Euclidean in a single frame.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path

import numpy as np

from flexauto.demos import DemoSet, read_frames_json
from flexauto.pbd import TaskModel, context
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.model import project_demos
from flexauto.pbd.tpgmm import TPGMM

ROOT = Path(__file__).resolve().parents[1]
PP = ROOT / "scenes" / "pick_place"


def median_time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall-clock time [s] of ``repeat`` calls (after one warm-up call), each starting
    with the context fit's memory empty (flexauto/pbd/context.py ``_MEMO``), as a new
    ``flexauto learn`` process does."""
    context._MEMO.clear()
    fn()
    times = []
    for _ in range(repeat):
        context._MEMO.clear()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per figure")
    parser.add_argument("--components", type=int, default=12, help="Gaussians (default 12)")
    args = parser.parse_args()
    K, n = args.components, args.repeat

    demos = DemoSet.from_folder(PP / "demos")
    frames = read_frames_json(PP / "frames.json")
    t_load = median_time(lambda: DemoSet.from_folder(PP / "demos"), n)
    t_fit = median_time(lambda: TaskModel.fit(demos, components=K), n)
    model = TaskModel.fit(demos, components=K)
    print(f"pick_place: {len(demos)} demonstrations x 200 samples, frames "
          f"{list(demos.frame_names)}, 7-D pose + {list(demos.extra_names)}, K={K}")  # fmt: skip
    print(f"learn:     load+validate+trim {1e3 * t_load:7.1f} ms + fit {1e3 * t_fit:7.1f} ms "
          f"= {t_load + t_fit:.3f} s ({model.gmm.n_iter} EM iterations; "
          "target <= 1 s)")  # fmt: skip
    t_auto = median_time(lambda: TaskModel.fit(demos, components="auto"), max(1, n // 2))
    auto = TaskModel.fit(demos, components="auto")
    print(f"learn --components auto: {t_auto:.3f} s (chose {auto.n_components})")
    shrink = CovarianceEstimator()  # what `flexauto learn` uses
    t_loo = median_time(
        lambda: TaskModel.fit(demos, components=K, estimator=shrink).validate(demos), max(1, n // 2)
    )
    print(f"learn + leave-one-out ({len(demos)} folds), K={K}: {t_loo:.3f} s "
          f"(target <= 10 s on 2 cores; load {os.getloadavg()[0]:.2f})")  # fmt: skip

    def learn_auto_loo() -> TaskModel:
        folder = DemoSet.from_folder(PP / "demos")
        return TaskModel.fit(folder, components="auto", estimator=shrink).validate(folder)

    t_all = median_time(learn_auto_loo, max(1, n // 2))
    context._MEMO.clear()
    c0 = time.process_time()
    chosen = learn_auto_loo()
    cpu = time.process_time() - c0
    print(f"learn (as `flexauto learn`: --estimator shrink, --components auto, leave-one-out): "
          f"{t_all:.3f} s (chose {chosen.n_components};"
          f" target <= 10 s on 2 cores; load {os.getloadavg()[0]:.2f}); ratio to target "
          f"{t_all / 10.0:.2f}; CPU time of one run {cpu:.3f} s (what a wall clock shows on an "
          "idle machine)")  # fmt: skip
    t_rep = median_time(lambda: model.reproduce(frames, samples=200), 10 * n)
    print(f"reproduce: 200 steps {1e3 * t_rep:.2f} ms (target <= 20 ms)")

    try:
        from gmr import GMM
    except ImportError:  # pragma: no cover - gmr is in the dev extra
        print("gmr not installed (pip install gmr): no comparison")
        return
    X = np.concatenate(
        [np.column_stack([d.s, d.position, d.quaternion, d.extras["grip"]]) for d in demos.demos]
    )  # (1800, 9) world data, quaternions as 4 plain numbers
    t_gmr = median_time(lambda: GMM(n_components=K, random_state=0).from_samples(X), n)
    print(f"gmr {version('gmr')}: GMM.from_samples, K={K}, single frame, Euclidean 9-D: "
          f"{1e3 * t_gmr:.1f} ms (its defaults: random init, R_diff=1e-4, "
          "n_iter<=100)")  # fmt: skip
    print(f"ours: TP-GMM, 2 frames, Riemannian (time x R^3 x S^3 x grip): {1e3 * t_fit:.1f} ms")
    print(f"ratio ours/gmr (whole fit): {t_fit / t_gmr:.2f} (target <= 2)")
    data = project_demos(demos, Manifold.pose(n_extra=1))
    man = Manifold.pose(n_extra=1)
    it = 50
    t_ours_it = median_time(lambda: TPGMM.fit(data, man, K, max_iter=it, tol=0.0), n) / it
    t_gmr_it = (
        median_time(
            lambda: GMM(n_components=K, random_state=0).from_samples(X, R_diff=0.0, n_iter=it), n
        )
        / it
    )
    print(f"per EM iteration ({it} forced iterations each): ours {1e3 * t_ours_it:.2f} ms, "
          f"gmr {1e3 * t_gmr_it:.2f} ms, ratio {t_ours_it / t_gmr_it:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
