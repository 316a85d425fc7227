"""How well task models generalize on the generated task family (issue 10); prints a table.

For every shape and seed: 6 demonstrations in random situations, a model per variant, 8 new
situations from the same distribution, compared with the motion that generated them. Columns:
worst start/end position [mm] and orientation [deg] over all situations, and the whole-path RMS
distance of the generating motion to the reproduced path [mm]: the median over situations (then
the median over seeds) and the worst. Run from the repository root:
``python tools/measure_family.py [--seeds 0 1 2] [--components 16]``. With ``--tube``: the
default model, calibrated by :meth:`TaskModel.validate`, and the share of ``--fresh`` (32) new
demonstrations' points inside its 2σ tube, per task (``--demos``: demonstrations fitted, 6).
Fewer new demonstrations measure the tube less precisely: the share of 8 of them scatters by
about +-3 % around the share of many (one task: 86.1 % with the first 8, 89.9 % with 48, and
86-93 % as the 5-95 % range of random sets of 8). With ``--per-context``: every situation's
whole-path RMS, its largest miss and the phase where it lies (``transit``: between two
frame-fixed pieces), and the RMS per tenth of the phase.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from flexauto.demos import DemoSet
from flexauto.demos.taskfamily import SHAPES, TaskFamily
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.model import TaskModel
from flexauto.pbd.selection import one_way_distances
from flexauto.pbd.validation import tube_distances

VARIANTS = {
    "TP-GMM, plain EM": dict(estimator=CovarianceEstimator.full(), context=False),
    "TP-GMM, shrinkage": dict(estimator=CovarianceEstimator(), context=False),
    "conditioned, plain EM": dict(estimator=CovarianceEstimator.full(), context=True),
    "conditioned, shrinkage (default)": dict(estimator=CovarianceEstimator(), context=True),
}


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(2 * np.arccos(np.clip(abs(np.dot(a, b)), 0.0, 1.0))))


def errors(
    fam: TaskFamily, model: TaskModel, rng: np.random.Generator, n: int = 8, label: str = ""
):
    """Worst start/end [mm, deg], median and worst whole-path RMS [mm] over ``n`` situations;
    with a ``label``, one line per situation is printed."""
    s = np.linspace(0.0, 1.0, 400)
    ends, angles, paths = [], [], []
    for _ in range(n):
        frames = fam.context(rng)
        gt = fam.ground_truth(frames)(s)
        traj = model.reproduce(frames, samples=300)
        for i in (0, -1):
            ends.append(np.linalg.norm(traj.position[i] - gt["position"][i]))
            angles.append(_angle(traj.quaternion[i], gt["quaternion"][i]))
        d = one_way_distances(gt["position"], traj.position)
        paths.append(np.sqrt(np.mean(d**2)))
        if label:
            at = s[np.argmax(d)]
            where = "fixed" if fam.fixed(np.array([at]))[0] else "transit"
            tenths = [np.sqrt(np.mean(d[(s >= a) & (s < a + 0.1)] ** 2)) for a in s[::40]]
            print(f"{label} situation {len(paths) - 1}: RMS {1e3 * paths[-1]:5.2f} mm, largest "
                  f"{1e3 * d.max():5.1f} mm at phase {at:.2f} ({where}); per tenth "
                  + " ".join(f"{1e3 * v:.1f}" for v in tenths))  # fmt: skip
    return 1e3 * max(ends), max(angles), 1e3 * float(np.median(paths)), 1e3 * max(paths)


def tube(seeds: list[int], components: int | str, n_demos: int = 6, n_fresh: int = 32) -> None:
    """Print, per task, the calibrated tube's share of new demonstrations' points."""
    from flexauto.pbd.validation import TUBE_QUANTILE

    inside_all = []
    for shape in SHAPES:
        for seed in seeds:
            fam = TaskFamily(shape)
            rng = np.random.default_rng(100 * seed + SHAPES.index(shape))
            with tempfile.TemporaryDirectory() as tmp:
                fam.write_demos(Path(tmp), n_demos, rng)
                demos = DemoSet.from_folder(tmp)
                model = TaskModel.fit(demos, components=components).validate(demos)
                fam.write_demos(Path(tmp) / "new", n_fresh, rng, prefix="new")
                fresh = DemoSet.from_folder(Path(tmp) / "new")
            d = np.concatenate(
                [tube_distances(model.reproduce(x.frames, samples=300), x.position)
                 for x in fresh.demos]
            )  # fmt: skip
            inside = float(np.mean(d <= TUBE_QUANTILE))
            inside_all.append(inside)
            print(f"{shape:6s} seed {seed}: K={model.n_components}, tube scale "
                  f"{model.tube_scale:.3f}, held-out (cross-fitted) "
                  f"{model.report['tube_calibrated']:.3f}, new demonstrations {inside:.3f} of "
                  f"{d.size} points")  # fmt: skip
    within = sum(0.90 <= v <= 0.99 for v in inside_all)
    print(
        f"{n_fresh} new demonstrations per task ({n_demos} fitted) inside the 2σ tube: "
        f"{min(inside_all):.3f}-{max(inside_all):.3f}, median {np.median(inside_all):.3f}; "
        f"{within} of {len(inside_all)} tasks within 90-99 % (load {os.getloadavg()[0]:.2f})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument(
        "--components", type=lambda v: v if v == "auto" else int(v), default=16,
        help="Gaussians, or auto (held-out choice, as learn does; --tube only)",
    )  # fmt: skip
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--tube", action="store_true", help="measure the calibrated tube instead")
    parser.add_argument("--fresh", type=int, default=32, help="new demonstrations (--tube)")
    parser.add_argument("--demos", type=int, default=6, help="demonstrations fitted (--tube)")
    parser.add_argument("--per-context", action="store_true", help="print every situation")
    args = parser.parse_args()
    if args.tube:
        tube(args.seeds, args.components, args.demos, args.fresh)
        return
    rows: dict[str, dict[str, list]] = {v: {s: [] for s in SHAPES} for v in args.variants}
    t0 = time.perf_counter()
    for shape in SHAPES:
        for seed in args.seeds:
            fam = TaskFamily(shape)
            rng = np.random.default_rng(100 * seed + SHAPES.index(shape))
            with tempfile.TemporaryDirectory() as tmp:
                fam.write_demos(Path(tmp), 6, rng)
                demos = DemoSet.from_folder(tmp)
            for v in args.variants:
                model = TaskModel.fit(demos, components=args.components, **VARIANTS[v])
                label = f"{v} | {shape} seed {seed}" if args.per_context else ""
                rng_new = np.random.default_rng(999 + seed)
                rows[v][shape].append(errors(fam, model, rng_new, 8, label))
    print(f"{len(args.seeds)} seeds x 8 new situations, 6 demonstrations, K={args.components}; "
          f"{time.perf_counter() - t0:.0f} s, load {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(f"{'model':34s} " + "  ".join(f"{s:>13s}" for s in SHAPES) + "  worst start/end")
    for v in args.variants:
        cells, worst_mm, worst_deg = [], 0.0, 0.0
        for shape in SHAPES:
            r = np.array(rows[v][shape])
            cells.append(f"{np.median(r[:, 2]):5.1f} ({r[:, 3].max():5.1f})")
            worst_mm, worst_deg = max(worst_mm, r[:, 0].max()), max(worst_deg, r[:, 1].max())
        print(f"{v:34s} " + "  ".join(cells) + f"  {worst_mm:.1f} mm / {worst_deg:.1f} deg")
    print("cells: whole-path RMS [mm], median (worst)")


if __name__ == "__main__":
    main()
