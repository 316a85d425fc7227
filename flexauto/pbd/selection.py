"""Choosing the number of Gaussians: BIC, checked against held-out demonstrations.

BIC alone can pick the wrong count on elongated, trajectory-like clusters: on our scenes it
stops short, and the reproduction then cuts corners. So the BIC choice is checked against the
next larger counts by how well a model fitted without one demonstration reproduces that
demonstration for its own frames (RMS distance between the two paths, both ways), over a few
held-out folds; a larger count replaces it only if its held-out error is clearly smaller.
The check never lowers the count: with few demonstrations the held-out error of unrelated
parts of the motion (e.g. a free transit) would otherwise decide.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from flexauto.demos.demoset import DemoSet
from flexauto.pbd.frames import frames_from_poses
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.tpgmm import TPGMM

__all__ = ["Selection", "path_rms", "select_components"]


def path_rms(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric RMS distance [m] between two polylines ``(N, 3)`` and ``(M, 3)``."""

    def one_way(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
        s, ab = poly[:-1], np.diff(poly, axis=0)
        den = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
        u = np.clip(np.einsum("nmi,mi->nm", p[:, None] - s, ab) / den, 0.0, 1.0)
        return np.min(np.linalg.norm(s + u[..., None] * ab - p[:, None], axis=2), axis=1)

    d = np.concatenate([one_way(a, b), one_way(b, a)])
    return float(np.sqrt(np.mean(d**2)))


@dataclass(frozen=True, eq=False)
class Selection:
    """Outcome of :func:`select_components`.

    Attributes:
        model: The chosen TP-GMM (fitted on all demonstrations).
        bic: BIC of every candidate count.
        heldout: Mean held-out path error [m] of the counts that were checked.
    """

    model: TPGMM
    bic: dict[int, float]
    heldout: dict[int, float]


def select_components(
    demos: DemoSet,
    data: np.ndarray,
    manifold: Manifold,
    candidates: Sequence[int],
    project: Callable[[DemoSet, Manifold], np.ndarray],
    reg: float = 1e-5,
    check: int = 2,
    folds: int = 3,
    margin: float = 0.1,
    progress: Callable[[TPGMM], None] | None = None,
) -> Selection:
    """Fit every candidate count; check the BIC choice against larger counts on held-out demos.

    Args:
        demos: The demonstrations (for the held-out folds).
        data: Their projection into every frame.  # (P, N, A)
        manifold: Manifold of a point.
        candidates: Component counts to try.
        project: The function that made ``data`` from ``demos``.
        reg: Covariance regularisation (see :meth:`TPGMM.fit`).
        check: How many larger counts (the next ones) to compare with the BIC choice.
        folds: Held-out demonstrations (evenly spread); no check with fewer than 3 demos.
        margin: Relative held-out improvement a larger count needs to replace the BIC choice.
        progress: Called with every fitted candidate.

    Returns:
        The chosen model and the scores.
    """
    models = {}
    for k in candidates:
        models[k] = TPGMM.fit(data, manifold, k, reg=reg)
        if progress is not None:
            progress(models[k])
    bic = {k: m.bic for k, m in models.items()}
    best = min(bic, key=bic.__getitem__)
    larger = sorted(k for k in bic if k > best)[:check]
    n = len(demos.demos)
    if n < 3 or not larger:
        return Selection(models[best], bic, {})
    held = sorted({round(i) for i in np.linspace(0, n - 1, min(folds, n))})
    errors: dict[int, list[float]] = {k: [] for k in [best, *larger]}
    s = np.linspace(0.0, 1.0, 100)
    for i in held:
        rest = replace(demos, demos=tuple(d for j, d in enumerate(demos.demos) if j != i))
        train = project(rest, manifold)
        out = demos.demos[i]
        frames = frames_from_poses(out.frames, demos.frame_names)
        for k in errors:
            m = TPGMM.fit(train, manifold, k, reg=reg)
            mu = m.reproduce(frames, s)[0]
            errors[k].append(path_rms(mu[:, :3], out.position))
    heldout = {k: float(np.mean(v)) for k, v in errors.items()}
    alt = min(larger, key=heldout.__getitem__)
    chosen = alt if heldout[alt] < (1.0 - margin) * heldout[best] else best
    return Selection(models[chosen], bic, heldout)
