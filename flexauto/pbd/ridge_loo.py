"""Ridge regressions of per-phase vectors on anchors, judged by leaving one demonstration out.

The frame conditioning (:mod:`flexauto.pbd.context`) fits, at every phase, a vector of the
tool (centred across demonstrations) as gains times the other frames' centred anchors plus an
intercept. :func:`ridge_fit` chooses the ridge strength per phase by the
leave-one-demonstration-out error; :func:`ridge_loo` also chooses which other frames (groups
of 4 anchors) the vector follows, the fewest within a parsimony margin of the best.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ridge_fit", "ridge_loo"]


def ridge_fit(
    C: np.ndarray,
    Y: np.ndarray,
    W: np.ndarray,
    R0: np.ndarray,
    strengths: np.ndarray,
    intercept_reg: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Ridge gains and an intercept, ``(S, c + 3)``, of ``Y[n, s] ≈ C[n] @ β[s] + c0[s]`` with
    the strength chosen per phase by leave-one-demonstration-out error, and that error ``(S,)``.

    The intercept ``c0`` is the weighted (across-path) mean the centring alone does not give:
    see :data:`~flexauto.pbd.context.INTERCEPT_REG`. It is penalised by ``R0`` (the mean
    motion's direction, where it would trade with the demonstrations' average timing) plus
    ``intercept_reg``; the gains by the ridge strength.

    Args:
        C: Centred anchors per demonstration.  # (D, 3, c)
        Y: Centred vectors per demonstration and phase.  # (D, S, 3)
        W: Weight matrices of the residuals per demonstration and phase.  # (D, S, 3, 3)
        R0: Penalty on the intercept per phase.  # (S, 3, 3)
        strengths: Ridge strengths tried, relative to the mean eigenvalue; the last is not
            tried (infinite: no gain).  # (K,)
        intercept_reg: Ridge on the intercept, relative to one demonstration's weight.
    """
    D, S, c = Y.shape[0], Y.shape[1], C.shape[2]
    Ca = np.concatenate([C, np.broadcast_to(np.eye(3), (D, 3, 3))], axis=2)  # (D, 3, c + 3)
    WC = np.einsum("nsrq,nqi->nsri", W, Ca)  # (D, S, 3, c + 3)
    A_n = np.einsum("nri,nsrk->nsik", Ca, WC)  # (D, S, c + 3, c + 3)
    b_n = np.einsum("nsri,nsr->nsi", WC, Y)  # (D, S, c + 3)
    A, b = A_n.sum(axis=0), b_n.sum(axis=0)
    unit = np.trace(A[:, :c, :c], axis1=1, axis2=2) / max(c, 1)  # (S,)
    base = np.zeros((S, c + 3, c + 3))
    base[:, c:, c:] = R0 + intercept_reg * np.eye(3)
    best = np.zeros((S, c + 3))
    best_err = np.full(S, np.inf)
    for lam in strengths[:-1] if c else [0.0]:
        reg = base.copy()
        reg[:, :c, :c] += (lam * np.maximum(unit, 1e-300))[:, None, None] * np.eye(c)
        g = np.linalg.solve(A[None] - A_n + reg, (b[None] - b_n)[..., None])[..., 0]  # (D, S, ·)
        r = Y - np.einsum("nri,nsi->nsr", Ca, g)  # each demonstration left out in turn
        err = np.einsum("nsr,nsrq,nsq->s", r, W, r)
        better = err < best_err
        if np.any(better):
            best[better] = np.linalg.solve((A + reg)[better], b[better][..., None])[..., 0]
            best_err = np.where(better, err, best_err)
    return best, best_err


def ridge_loo(
    C: np.ndarray,
    Y: np.ndarray,
    W: np.ndarray,
    R0: np.ndarray,
    strengths: np.ndarray,
    intercept_reg: float,
    parsimony: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Gains and intercept ``(S, m + 3)`` of ``Y[n, s] ≈ C[n] @ β[s] + c0[s]``, and their
    leave-one-out error ``(S,)``.

    Per phase the other frames (groups of 4 anchors) the vector follows are chosen: every subset
    is fitted (:func:`ridge_fit`), and the subset with the fewest frames whose
    leave-one-demonstration-out error is within ``parsimony`` of the best wins (no frame at
    all, the intercept alone, is a candidate). With few demonstrations a frame that happened
    to move with the one that matters would otherwise be taken as well.

    Args:
        C: Centred anchors per demonstration.  # (D, 3, m)
        Y: Centred vectors per demonstration and phase.  # (D, S, 3)
        W: Residual weights as in :func:`ridge_fit`.  # (D, S, 3, 3)
        R0: Intercept penalty as in :func:`ridge_fit`.  # (S, 3, 3)
        strengths: As in :func:`ridge_fit`.  # (K,)
        intercept_reg: As in :func:`ridge_fit`.
        parsimony: A frame more must lower the leave-one-out error by more than this share.
    """
    m, S = C.shape[2], Y.shape[1]
    groups = m // 4
    masks = sorted(range(2**groups), key=lambda k: bin(k).count("1"))
    gains, errs = [], []
    for mask in masks:
        cols = [c for g in range(groups) if mask >> g & 1 for c in range(4 * g, 4 * g + 4)]
        full = np.zeros((S, m + 3))
        g, err = ridge_fit(C[:, :, cols], Y, W, R0, strengths, intercept_reg)
        full[:, cols], full[:, m:] = g[:, :-3], g[:, -3:]
        gains.append(full)
        errs.append(err)
    E = np.stack(errs)  # (masks, S)
    limit = (1.0 + parsimony) * E.min(axis=0)
    ok = limit[None] >= E
    pick = np.argmax(ok, axis=0)  # the first (fewest frames) within the margin
    s = np.arange(S)
    return np.stack(gains)[pick, s], E[pick, s]
