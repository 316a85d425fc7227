"""Each frame's local motion conditioned on where the other task frames are.

Why: in a free move between two frames that move independently (the tool leaves a pose fixed to
frame A and heads for a pose fixed to frame B) the motion seen from A depends on where B sits
relative to A: ``x_A(s) = (1 - w) a + w (t_AB + R_AB b)``. A TP-GMM estimates each frame's local
mean by averaging over demonstrations in which the *other* frame sat elsewhere, so at a new
situation both frames' means are wrong by an amount proportional to how far the other frame moved,
and as the two errors are perfectly correlated the product of Gaussians cannot cancel them: on
the generated task family (:mod:`flexauto.demos.taskfamily`) the whole path then misses the
generating motion by 8-14 mm (median), 30 mm at worst, while the frame-fixed parts are within 2 mm.

What: a motion made of poses rigidly attached to frames, and blends between them, is *linear* in
the other frames' origins and axes seen from a frame. So each frame's local tool pose is written
as four vectors (the tool position and its three axes scaled to :data:`RADIUS`), and each vector
at phase ``s`` as the across-demonstration mean plus ``Σ_i β_i(s) (a_i - ā_i)``, where ``a_i`` are
the other frames' origins and axis tips (:func:`anchors`) seen from that frame, and ``β_i(s)``
are scalars (the same for the three coordinates: a rigid attachment). With ``m = 4`` anchors per
other frame this is ``m`` unknowns per vector and phase, from three equations per demonstration.
The gains are ridge estimates whose strength is chosen per phase by leave-one-demonstration-out
error (a strength that zeroes the gains is a candidate, so a frame-fixed piece, where the other
frames explain nothing, keeps the TP-GMM's mean). At reproduction each frame's GMR mean is moved
by the gains times the new situation's anchors; orientation from the moved axes by the nearest
rotation (polar decomposition). Covariances, the product, the tube are the TP-GMM's.

Measured on the family (4 shapes x 3 seeds, 6 demonstrations, 16 Gaussians, shrinkage
estimator, 8 new situations each; whole-path RMS distance of the generating motion to the
reproduced path, median over situations then over seeds; worst start/end over all):

========================================  ======  =====  =====  =====  ==================
model                                     reach   arc    press  place  worst start/end
========================================  ======  =====  =====  =====  ==================
TP-GMM (product of frame Gaussians)       see     table  in     tests
conditioned on other frames (this)
========================================  ======  =====  =====  =====  ==================

Tried and rejected (same measurement, 2 seeds): conditioning each Gaussian of the mixture on the
other frames' origins, relative rotations or axes in the joint Gaussian (GMR on time and
context): 6 demonstrations cannot determine a full gain matrix, start/end errors grew to
16-700 mm; the same inside EM: EM then splits the transit into one Gaussian per demonstration
and does not converge; per-phase full-matrix gains on the relative rotation for orientation:
orientation ends 10-80 deg; scaling the covariances by the unexplained share: no better.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flexauto.geometry import qmatrix
from flexauto.pbd.frames import TaskFrame

__all__ = ["GRID", "RADIUS", "FrameContext", "anchors"]

RADIUS = 0.1  # [m] axis tips of frames and tool: makes the gains of axes and origins alike
GRID = 101  # phases at which the gains are estimated (interpolated between)
_STRENGTHS = np.r_[np.logspace(-6.0, 2.0, 17), np.inf]  # ridge, relative to the mean eigenvalue


def anchors(frames: Sequence[TaskFrame], j: int) -> np.ndarray:
    """The other frames' origins and axis tips seen from frame ``j``.  # (3, 4 (P - 1))

    For every other frame ``k``: ``A_j⁻¹ (b_k - b_j)`` and ``RADIUS A_j⁻¹ A_k e_i`` (the axis tips
    relative to that origin).
    """
    fj = frames[j]
    cols = []
    for k, fk in enumerate(frames):
        if k == j:
            continue
        cols.append(np.linalg.solve(fj.A, fk.b - fj.b)[:, None])
        cols.append(RADIUS * np.linalg.solve(fj.A, fk.A))
    return np.hstack(cols)


def tool_vectors(x: np.ndarray) -> np.ndarray:
    """Position and ``RADIUS`` times the axes of local poses ``[x, y, z, qw, qx, qy, qz, ...]``.

    Shapes: ``(T, A) -> (T, 4, 3)``.
    """
    q = x[:, 3:7] / np.linalg.norm(x[:, 3:7], axis=1, keepdims=True)
    return np.concatenate([x[:, None, :3], RADIUS * np.swapaxes(qmatrix(q), 1, 2)], axis=1)


def _ridge_loo(C: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gains ``(S, m)`` of ``Y[n, s] ≈ C[n] @ β[s]`` with the ridge strength chosen per phase by
    leave-one-demonstration-out error, and that error ``(S,)``.

    Args:
        C: Centred anchors per demonstration.  # (D, 3, m)
        Y: Centred vectors per demonstration and phase.  # (D, S, 3)
    """
    D, _, m = C.shape
    A = np.einsum("nri,nrk->ik", C, C)  # (m, m)
    b = np.einsum("nri,nsr->si", C, Y)  # (S, m)
    A_n = np.einsum("nri,nrk->nik", C, C)
    b_n = np.einsum("nri,nsr->nsi", C, Y)
    unit = max(float(np.trace(A)) / m, 1e-300)
    best = np.zeros((Y.shape[1], m))
    best_err = np.sum(Y**2, axis=(0, 2))  # the infinite strength: no gain
    for lam in _STRENGTHS[:-1] * unit:
        reg = lam * np.eye(m)
        err = np.zeros(Y.shape[1])
        for n in range(D):
            g = np.linalg.solve(A - A_n[n] + reg, (b - b_n[n]).T).T  # (S, m)
            err += np.sum((Y[n] - np.einsum("ri,si->sr", C[n], g)) ** 2, axis=1)
        better = err < best_err
        if np.any(better):
            best[better] = np.linalg.solve(A + reg, b[better].T).T
            best_err = np.where(better, err, best_err)
    return best, best_err


@dataclass(frozen=True, eq=False)
class FrameContext:
    """Gains of every frame's local tool pose on the other frames' anchors (see the module).

    Attributes:
        phase: Phases of the gains.  # (S,)
        anchor_mean: Mean anchors of the demonstrations, per frame.  # (P, 3, m)
        gains: ``β`` per frame, phase, tool vector (position, 3 axes) and anchor.  # (P, S, 4, m)
        explained: Share of the across-demonstration spread of the tool position and axes
            that the gains predict for a left-out demonstration, per frame and phase.  # (P, S, 2)
    """

    phase: np.ndarray
    anchor_mean: np.ndarray
    gains: np.ndarray
    explained: np.ndarray

    @classmethod
    def fit(
        cls, data: np.ndarray, demo_ids: np.ndarray, frames: Sequence[Sequence[TaskFrame]]
    ) -> FrameContext | None:
        """Estimate the gains from the training data.

        Args:
            data: Training points seen from each frame, time first, pose next.  # (P, N, A)
            demo_ids: Demonstration index of every point.  # (N,)
            frames: Every demonstration's frames, in model order.

        Returns:
            The context, or ``None`` with one frame or fewer than 3 demonstrations (nothing to
            condition on, or no demonstration to leave out).
        """
        X = np.asarray(data, dtype=float)
        ids = np.asarray(demo_ids, dtype=int)
        P, D = X.shape[0], len(frames)
        if P < 2 or D < 3:
            return None
        s = np.linspace(0.0, 1.0, GRID)
        means, gains, explained = [], [], []
        for j in range(P):
            V = np.stack([tool_vectors(_at_phases(X[j, ids == n], s)) for n in range(D)])
            V -= V.mean(axis=0)  # (D, S, 4, 3)
            C = np.stack([anchors(f, j) for f in frames])  # (D, 3, m)
            means.append(C.mean(axis=0))
            C = C - means[-1]
            fits = [_ridge_loo(C, V[:, :, v]) for v in range(4)]
            gains.append(np.stack([g for g, _ in fits], axis=1))
            err = np.stack([e for _, e in fits], axis=1)  # (S, 4)
            tot = np.maximum(np.sum(V**2, axis=(0, 3)), 1e-300)
            explained.append(
                np.stack([1 - err[:, 0] / tot[:, 0], 1 - err[:, 1:].sum(1) / tot[:, 1:].sum(1)], 1)
            )
        return cls(s, np.stack(means), np.stack(gains), np.clip(np.stack(explained), 0.0, 1.0))

    def condition(
        self, frames: Sequence[TaskFrame], j: int, t: np.ndarray, mu: np.ndarray
    ) -> np.ndarray:
        """Frame ``j``'s local means moved to the situation ``frames``.

        Args:
            frames: The situation's frames, in model order.
            j: Which frame.
            t: Phases of the means.  # (T,)
            mu: Local means ``[x, y, z, qw, qx, qy, qz, extras...]``.  # (T, A)

        Returns:
            The conditioned means.  # (T, A)
        """
        from scipy.spatial.transform import Rotation  # here: `flexauto --help` loads no scipy

        dc = anchors(frames, j) - self.anchor_mean[j]  # (3, m)
        g = self.gains[j].reshape(self.phase.size, -1)
        beta = np.stack([np.interp(t, self.phase, c) for c in g.T], axis=1)
        dv = np.einsum("ri,tvi->tvr", dc, beta.reshape(t.size, 4, -1))  # (T, 4, 3)
        out = np.array(mu, dtype=float)
        out[:, :3] += dv[:, 0]
        q = out[:, 3:7] / np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
        axes = qmatrix(q) + np.swapaxes(dv[:, 1:], 1, 2) / RADIUS
        U, _, Vt = np.linalg.svd(axes)
        fix = np.ones((t.size, 3))
        fix[:, 2] = np.sign(np.linalg.det(U @ Vt))
        R = (U * fix[:, None, :]) @ Vt  # nearest rotation
        qn = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
        out[:, 3:7] = qn * np.sign(np.sum(qn * q, axis=1, keepdims=True))
        return out

    def summary(self, names: Sequence[str]) -> dict[str, dict[str, float | None]]:
        """Per frame, the largest share of the position spread the other frames explain, and
        the phase span where it exceeds one half (JSON-ready)."""
        out = {}
        for j, name in enumerate(names):
            e = self.explained[j, :, 0]
            span = self.phase[e > 0.5]
            out[name] = {
                "max_explained": round(float(e.max()), 3),
                "from_phase": round(float(span.min()), 3) if span.size else None,
                "to_phase": round(float(span.max()), 3) if span.size else None,
            }
        return out

    def __repr__(self) -> str:
        P, S, _, m = self.gains.shape
        return f"FrameContext(frames={P}, phases={S}, anchors={m})"


def _at_phases(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """One demonstration's local points ``(N, 1 + A)`` (time first) linearly interpolated at the
    phases ``s (S,)``, time dropped.  # (S, A)"""
    order = np.argsort(x[:, 0], kind="stable")
    x = x[order]
    return np.stack([np.interp(s, x[:, 0], x[:, c]) for c in range(1, x.shape[1])], axis=1)
