"""The data-only part of the frame conditioning, estimated once per set of demonstrations.

:meth:`flexauto.pbd.context.FrameContext.fit` takes from the demonstrations alone (not from the
GMR mean) the gains of every frame's tool vectors on the other frames' anchors, the share of
the spread they explain, the demonstrations' phase-aligned mean vectors and the fits'
intercepts (:func:`estimate`). That part does not depend on the Gaussian count, so it is
remembered (:data:`MEMO`): the held-out choice of the count fits every fold for every count,
and the pick-and-place set's ``learn`` makes 5 distinct estimates for 19 context fits, a
6-demonstration ``place`` task 4 for 13.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from flexauto.pbd import anchors as _anchors
from flexauto.pbd.anchors import anchors, tool_vectors
from flexauto.pbd.frames import TaskFrame
from flexauto.pbd.ridge_loo import ridge_loo

__all__ = ["MEMO", "MEMO_SIZE", "ContextEstimate", "EstimateSettings", "across_path", "estimate"]


class EstimateSettings(NamedTuple):
    """The settings an estimate depends on (the constants of :mod:`flexauto.pbd.context`)."""

    grid: int  # phases at which the gains are estimated
    parsimony: float  # a frame more must lower the leave-one-out error by more than this share
    slow: float  # [m per unit phase] below this speed timing does not matter (across_path)
    smooth: float  # [phase] standard deviation of the smoothing of gains along the phase
    intercept_reg: float  # ridge on the fits' intercept, relative to one demonstration's weight
    along_reg: float  # ... plus this along the mean motion, where it would move the timing
    strengths: np.ndarray  # ridge strengths tried, relative to the mean eigenvalue  # (K,)


class ContextEstimate(NamedTuple):
    """What :meth:`FrameContext.fit <flexauto.pbd.context.FrameContext.fit>` estimates from the
    demonstrations alone (not from the GMR mean): the same for every Gaussian count fitted on
    one set of demonstrations."""

    phase: np.ndarray  # (S,)
    anchor_mean: np.ndarray  # (P, 3, m)
    gains: np.ndarray  # smoothed  # (P, S, 4, m)
    explained: np.ndarray  # smoothed  # (P, S, 2)
    vbar: np.ndarray  # the demonstrations' phase-aligned mean tool vectors  # (P, S, 4, 3)
    intercepts: np.ndarray  # smoothed  # (P, S, 4, 3)


MEMO: OrderedDict[bytes, ContextEstimate] = OrderedDict()
MEMO_SIZE = 64  # estimates remembered (tens of kB each)


def estimate(
    X: np.ndarray, ids: np.ndarray, frames: Sequence[Sequence[TaskFrame]], cfg: EstimateSettings
) -> ContextEstimate:
    """The gains, explained shares, mean vectors and intercepts of :meth:`FrameContext.fit
    <flexauto.pbd.context.FrameContext.fit>`, remembered by a digest of the data, ids, frames
    and the settings (read-only arrays).

    Args:
        X: Training points seen from each frame, time first, pose next.  # (P, N, A)
        ids: Demonstration index of every point.  # (N,)
        frames: Every demonstration's frames, in model order.
        cfg: The settings.
    """
    h = hashlib.blake2b(digest_size=20)
    settings = (_anchors.RADIUS, cfg.grid, cfg.parsimony, cfg.slow, cfg.smooth,
                cfg.intercept_reg, cfg.along_reg)  # fmt: skip
    for a in (
        np.array(settings),
        cfg.strengths,
        X,
        ids,
        *(np.r_[f.A.ravel(), f.b] for fs in frames for f in fs),
    ):
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    key = h.digest()
    if key in MEMO:
        MEMO.move_to_end(key)
        return MEMO[key]
    P, D = X.shape[0], len(frames)
    s = np.linspace(0.0, 1.0, cfg.grid)
    means, gains, explained, vbars, intercepts = [], [], [], [], []
    for j in range(P):
        V = np.stack([tool_vectors(_at_phases(X[j, ids == n], s)) for n in range(D)])
        dV = np.gradient(V, s, axis=1)  # (D, S, 4, 3)
        W = across_path(dV, cfg.slow)  # (D, S, 4, 3, 3)
        R0 = cfg.along_reg * (np.eye(3) - across_path(dV.mean(axis=0), cfg.slow))  # (S, 4, 3, 3)
        vbars.append(V.mean(axis=0))
        V -= vbars[-1]  # (D, S, 4, 3)
        C = np.stack([anchors(f, j) for f in frames])  # (D, 3, m)
        means.append(C.mean(axis=0))
        C = C - means[-1]
        fits = [
            ridge_loo(C, V[:, :, v], W[:, :, v], R0[:, v], cfg.strengths, cfg.intercept_reg,
                      cfg.parsimony)
            for v in range(4)
        ]  # fmt: skip
        g = np.stack([g for g, _ in fits], axis=1)  # (S, 4, m + 3)
        gains.append(g[..., :-3])
        intercepts.append(g[..., -3:])
        err = np.stack([e for _, e in fits], axis=1)  # (S, 4)
        tot = np.maximum(np.einsum("nsvr,nsvrq,nsvq->sv", V, W, V), 1e-300)  # (S, 4)
        explained.append(
            np.stack([1 - err[:, 0] / tot[:, 0], 1 - err[:, 1:].sum(1) / tot[:, 1:].sum(1)], 1)
        )
    smooth = _smoother(s, cfg.smooth)
    est = ContextEstimate(
        s, np.stack(means), smooth(np.stack(gains)),
        smooth(np.clip(np.stack(explained), 0.0, 1.0)), np.stack(vbars),
        smooth(np.stack(intercepts)),
    )  # fmt: skip
    for a in est:
        a.setflags(write=False)
    MEMO[key] = est
    while len(MEMO) > MEMO_SIZE:
        MEMO.popitem(last=False)
    return est


def _smoother(phase: np.ndarray, sd: float) -> Callable[[np.ndarray], np.ndarray]:
    """Gaussian smoothing along axis 1 (the phases) with a standard deviation of ``sd`` [phase]
    (edges held): returns a function ``(P, S, ...) -> (P, S, ...)``.

    The leave-one-out choice of strength and frames is made phase by phase; where it switches,
    the gains would step, and the tool's axes with them (a 4-5 deg turn within one of 200 steps
    on the shipped pick-and-place, where the demonstrations turn at most 0.9 deg a step).
    """
    step = float(phase[1] - phase[0])
    half = max(1, int(np.ceil(3.0 * sd / step)))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) * step / sd) ** 2)
    k /= k.sum()

    def run(x: np.ndarray) -> np.ndarray:
        pad = np.concatenate([np.repeat(x[:, :1], half, 1), x, np.repeat(x[:, -1:], half, 1)], 1)
        width = 2 * half + 1
        win = [np.tensordot(k, pad[:, i : i + width], axes=(0, 1)) for i in range(x.shape[1])]
        return np.stack(win, axis=1)

    return run


def across_path(dV: np.ndarray, slow: float) -> np.ndarray:
    """Weights that ignore a residual's part along the motion: ``I - v vᵀ / (|v|² + ε²)``.

    Demonstrations differ in timing: at one phase one demonstration is a little ahead of
    another along the path, by up to a few centimetres in a fast transit. That part of the
    spread is timing, not situation, so the gains are fitted to the deviations across the
    path. ``ε`` (``slow`` [m per unit phase]) keeps slow parts fully weighted.

    Shapes: ``(..., 3) -> (..., 3, 3)``.
    """
    outer = dV[..., :, None] * dV[..., None, :]
    return np.eye(3) - outer / (np.sum(dV * dV, axis=-1)[..., None, None] + slow**2)


def _at_phases(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """One demonstration's local points ``(N, 1 + A)`` (time first) linearly interpolated at the
    phases ``s (S,)``, time dropped.  # (S, A)"""
    order = np.argsort(x[:, 0], kind="stable")
    x = x[order]
    return np.stack([np.interp(s, x[:, 0], x[:, c]) for c in range(1, x.shape[1])], axis=1)
