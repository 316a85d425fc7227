"""The component count of plain EM by BIC, checked against larger counts on held-out demos.

The selection the shipped pipelines (``flexauto demo``, ``synthesize --scene``, ``validate``)
were tuned with, kept for :meth:`TaskModel.fit` without an estimator. It counts samples, not
demonstrations, in the BIC penalty (too weak for trajectory data, issue 10): the BIC choice is
checked against the next ``check`` larger counts by the held-out path error over a few folds,
and a larger count replaces it only if clearly better. ``flexauto learn`` uses
:func:`flexauto.pbd.selection.select_components` instead.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from flexauto.demos.demoset import DemoSet
from flexauto.pbd.frames import frames_from_poses
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.selection import path_rms
from flexauto.pbd.tpgmm import TPGMM

__all__ = ["LEGACY_CANDIDATES", "select_by_bic"]

LEGACY_CANDIDATES = tuple(range(3, 13))


def select_by_bic(
    demos: DemoSet,
    data: np.ndarray,
    manifold: Manifold,
    candidates: Sequence[int],
    project: Callable[[DemoSet, Manifold], np.ndarray],
    reg: float = 1e-5,
    check: int = 2,
    folds: int = 3,
    margin: float = 0.1,
) -> tuple[TPGMM, str]:
    """The chosen plain-EM model and a note (non-empty when it is the largest count tried)."""
    models = {k: TPGMM.fit(data, manifold, k, reg=reg) for k in candidates}
    bic = {k: m.bic for k, m in models.items()}
    best = min(bic, key=bic.__getitem__)
    larger = sorted(k for k in bic if k > best)[:check]
    chosen = best
    n = len(demos.demos)
    if n >= 3 and larger:
        held = sorted({round(i) for i in np.linspace(0, n - 1, min(folds, n))})
        errors: dict[int, list[float]] = {k: [] for k in [best, *larger]}
        s = np.linspace(0.0, 1.0, 100)
        for i in held:
            rest = replace(demos, demos=tuple(d for j, d in enumerate(demos.demos) if j != i))
            train = project(rest, manifold)
            out = demos.demos[i]
            frames = frames_from_poses(out.frames, demos.frame_names)
            for k in errors:
                mu = TPGMM.fit(train, manifold, k, reg=reg).reproduce(frames, s)[0]
                errors[k].append(path_rms(mu[:, :3], out.position))
        heldout = {k: float(np.mean(v)) for k, v in errors.items()}
        alt = min(larger, key=heldout.__getitem__)
        chosen = alt if heldout[alt] < (1.0 - margin) * heldout[best] else best
    note = ""
    if chosen == max(candidates):
        note = (
            f"K={chosen} is the largest count tried ({min(candidates)}..{max(candidates)}, BIC "
            "counting samples); it may be too few or too many: give --components or use "
            "`flexauto learn`'s held-out selection"
        )
    return models[chosen], note
