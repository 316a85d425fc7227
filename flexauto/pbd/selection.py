"""Choosing the number of Gaussians by how well the model predicts demonstrations it never saw.

Samples within one demonstration are strongly correlated, so a criterion that counts samples
(BIC over 600 points of 3 demonstrations) barely penalises complexity and keeps adding
Gaussians. Here every candidate count is fitted without one demonstration and asked for that
demonstration's frames, over a few held-out folds spread over the set; the score is the mean
path error plus the mean start/end error [m] (:mod:`flexauto.pbd.validation`). The smallest
count whose score is within ``margin`` of the best wins (parsimony). When that count is the
largest one tried, the search extends by factors of 1.5 up to ``limit``; if it still ends
there, :attr:`Selection.at_range_end` says so and :attr:`Selection.note` explains it in words.
With fewer than 3 demonstrations no fold is possible: the BIC with the demonstration count as
sample size decides, and the note says that.

Within :func:`folds_mapped_by` the held-out folds are computed by a given map, e.g. each in a
forked process (``synthesize --scene`` learning the scene's task on an empty cache): every
fold fits and reproduces the same way, and the scores are summed in the same order, so the
choice and the scores are the same.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexauto.demos.demoset import DemoSet
from flexauto.errors import PbdError

__all__ = ["FoldMap", "Selection", "folds_mapped_by", "one_way_distances", "path_rms",
           "select_components"]  # fmt: skip

FoldMap = Callable[[Callable[[int], Any], Sequence[int]], Sequence[Any]]
"""``fold_map(fn, folds)`` returns ``[fn(f) for f in folds]``, computed where it likes."""

_FOLD_MAP: ContextVar[FoldMap | None] = ContextVar("flexauto_pbd_fold_map", default=None)


@contextmanager
def folds_mapped_by(fold_map: FoldMap) -> Iterator[None]:
    """Within: :func:`select_components` computes its held-out folds with ``fold_map``."""
    token = _FOLD_MAP.set(fold_map)
    try:
        yield
    finally:
        _FOLD_MAP.reset(token)


def one_way_distances(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance [m] of every point ``p (N, 3)`` to the polyline ``poly (M, 3)``.  # (N,)"""
    s, ab = poly[:-1], np.diff(poly, axis=0)
    den = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    u = np.clip(np.einsum("nmi,mi->nm", p[:, None] - s, ab) / den, 0.0, 1.0)
    return np.min(np.linalg.norm(s + u[..., None] * ab - p[:, None], axis=2), axis=1)


def path_rms(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric RMS distance [m] between two polylines ``(N, 3)`` and ``(M, 3)``."""
    d = np.concatenate([one_way_distances(a, b), one_way_distances(b, a)])
    return float(np.sqrt(np.mean(d**2)))


@dataclass(frozen=True, eq=False)
class Selection:
    """Outcome of :func:`select_components`.

    Attributes:
        components: The chosen count.
        scores: Held-out score [m] of every count tried (path + start/end error).
        bic: BIC (demonstrations as sample size) of the full-data fits that were made.
        at_range_end: The best count was the largest allowed (``limit``).
        folds: The held-out demonstrations' indices.
        note: A sentence for the engineer (empty when nothing needs saying).
        heldout: Per count, the held-out results (:class:`~flexauto.pbd.validation.HeldOut`).
    """

    components: int
    scores: dict[int, float]
    bic: dict[int, float] = field(default_factory=dict)
    at_range_end: bool = False
    folds: tuple[int, ...] = ()
    note: str = ""
    heldout: dict[int, list] = field(default_factory=dict)


def select_components(
    demos: DemoSet,
    fit: Callable[[DemoSet, int], object],
    candidates: Sequence[int],
    limit: int,
    folds: int = 3,
    margin: float = 0.05,
    progress: Callable[[int, float], None] | None = None,
    every: int = 4,
) -> Selection:
    """Pick a component count by held-out reproduction error.

    Args:
        demos: The demonstrations.
        fit: ``fit(demos, k)`` makes a model with ``reproduce(frames, samples=...)`` and a
            ``gmm`` (:class:`~flexauto.pbd.tpgmm.TPGMM`).
        candidates: Counts to try, increasing (the search extends by factors of 1.5).
        limit: Largest count allowed (e.g. a tenth of the points per frame).
        folds: Held-out demonstrations, evenly spread over the set.
        margin: Relative score margin within which the smaller count wins.
        progress: Called with ``(k, score)`` for every count tried.
        every: The folds are fitted on every ``every``-th sample of each demonstration
            (:func:`~flexauto.pbd.validation.thin`).
    """
    from flexauto.pbd.validation import leave_one_out, thin

    cands = sorted({int(k) for k in candidates if 1 <= k <= limit})
    if not cands:
        raise PbdError(f"no candidate component count in {list(candidates)} is within 1..{limit}")
    n = len(demos)
    if n < 3:
        return _select_by_bic(demos, fit, cands)
    held = tuple(sorted({round(i) for i in np.linspace(0, n - 1, min(folds, n))}))
    scores: dict[int, float] = {}
    results: dict[int, list] = {}
    thinned = thin(demos, every)
    fold_map = _FOLD_MAP.get()

    def held_out(k: int, folds: list[int]) -> list:
        """The held-out results of count ``k`` on ``folds``."""
        return leave_one_out(thinned, lambda d: fit(d, k), folds)

    def record(k: int, res: list) -> None:
        results[k] = res
        s = float(np.mean([r.path_mm + 0.5 * (r.start_mm + r.end_mm) for r in res])) / 1e3
        scores[k] = s
        if progress is not None:
            progress(k, s)

    def score(*ks: int) -> None:
        if fold_map is None:
            for k in ks:
                record(k, held_out(k, list(held)))
            return
        # each fold's counts together, computed where fold_map puts them
        per_fold = fold_map(lambda f: [held_out(k, [f])[0] for k in ks], list(held))
        for i, k in enumerate(ks):
            record(k, [fold[i] for fold in per_fold])

    def choice() -> int:
        best_score = min(scores.values())
        return min(k for k, s in scores.items() if s <= (1.0 + margin) * best_score)

    score(*cands)
    while choice() == max(scores) and max(scores) < limit:
        score(min(max(max(scores) + 2, round(1.5 * max(scores))), limit))
    chosen = choice()
    end = chosen == max(scores)
    note = _range_end_note(chosen, limit) if end else ""
    return Selection(chosen, scores, {}, end, held, note, results)


def _select_by_bic(
    demos: DemoSet, fit: Callable[[DemoSet, int], object], cands: list[int]
) -> Selection:
    """The count of ``cands`` with the lowest BIC, for sets too small for a held-out check."""
    n = len(demos)
    bic = {k: float(fit(demos, k).gmm.bic) for k in cands}  # type: ignore[attr-defined]
    best = min(bic, key=bic.__getitem__)
    end = best == cands[-1]
    note = (
        f"only {n} demonstration(s): too few to choose the number of Gaussians on held-out "
        f"demonstrations, K={best} chosen by BIC"
    ) + (f", the largest count tried ({best})" if end else "")
    return Selection(best, {}, bic, end, (), note)


def _range_end_note(chosen: int, limit: int) -> str:
    """The note for a held-out selection that stopped at the largest count allowed."""
    return (
        f"K={chosen} is the largest count allowed ({limit}: a tenth of the points per "
        "frame) and the held-out error was still falling; resample the demonstrations "
        "with more points (--resample) or give the count (--components)"
    )
