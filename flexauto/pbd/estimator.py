"""How each frame's local covariances are estimated from a few demonstrations.

The product of Gaussians trusts every frame in proportion to its precision. A frame's local
covariance is estimated from the demonstrations; with few of them (six demonstrations cannot
span the six pose directions of a frame) the sample covariance has directions in which the
demonstrations barely differ, and plain EM reads those as *invariances*: the frame is then
trusted where nobody showed anything, and a new situation that moves the frame that way moves
the motion with it (the 184 mm miss of issue 10). Samples of one demonstration are strongly
correlated, so the number of independent samples behind a covariance is the number of
demonstrations a component covers, not its number of points.

:class:`CovarianceEstimator` works on the *residual* covariance of a component, the spread
about its time-varying mean (``C = Σ_oo - Σ_ot Σ_to / σ_tt``), so the regression on time (the
shape of the motion) is left as estimated, and applies after every M-step:

1. *Shrinkage by demonstrations*: ``C = (n Ĉ + ν diag Ĉ) / (n + ν)`` with ``n`` the effective
   number of demonstrations of the component (``(Σ_d r_d)² / Σ_d r_d²`` of its
   responsibility mass ``r_d`` per demonstration) and ``ν = prior_demos``. A coupling between
   directions (e.g. where the tool is and how it is turned, seen from a frame) must be shown by
   many demonstrations before the product may trust it.
2. *Floor*: the sensor noise (1 mm, 1 deg) added to every position and orientation variance, so
   no frame claims to be more certain than the tracker can measure.
3. *Blocks* (optional, off by default): position, orientation and extras as separate blocks.

Chosen by measurement on the generated task family (``flexauto.demos.taskfamily``; 6
demonstrations each of reach/arc/press/place, 3 seeds, 8 new situations each, 14 Gaussians;
worst new-situation start/end error over all 12 tasks, mean of the per-task worst):

=========================  ==========  ==========  =========
estimator                  worst [mm]  mean [mm]   worst deg
=========================  ==========  ==========  =========
plain EM (``full()``)      209         70          44
blocks + ν=2 + floor       8.1         3.4         2.4
full + ν=1 + floor         5.9         2.6         3.5
full + ν=2, no floor       7.6         3.2         1.2
full + ν=2 + floor         3.1         2.1         2.7
full + ν=4 + floor         2.3         1.9         2.1
=========================  ==========  ==========  =========

(plain EM: 2 seeds, 17-209 mm per task.) The default is the last row. This table is the plain
product of frame Gaussians; the free moves between frames are the business of
:mod:`flexauto.pbd.context` (each frame's mean conditioned on the other frames, the default of
``TaskModel.fit``), whose table measures the whole path. Its tube holds 96-99 % of
left-out demonstrations' points. ``CovarianceEstimator.full()`` is plain EM (pbdlib,
riepybdlib, the paper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexauto.pbd.manifold import Manifold

__all__ = ["CovarianceEstimator", "effective_demos"]


def effective_demos(gamma: np.ndarray, demo_ids: np.ndarray | None) -> np.ndarray:
    """Effective number of demonstrations behind each component.  # (K,)

    Args:
        gamma: Responsibilities.  # (N, K)
        demo_ids: Demonstration index of every point, or ``None`` (every point independent).
    """
    if demo_ids is None:
        return gamma.sum(axis=0)
    ids = np.asarray(demo_ids)
    n_d = int(ids.max()) + 1
    r = np.zeros((n_d, gamma.shape[1]))
    np.add.at(r, ids, gamma)
    return r.sum(axis=0) ** 2 / np.maximum((r**2).sum(axis=0), 1e-300)


@dataclass(frozen=True)
class CovarianceEstimator:
    """Structure, shrinkage and floor of the local covariances (see the module text).

    Attributes:
        blocks: Estimate position, orientation and extras as separate blocks (each keeps its
            coupling to time).
        prior_demos: ``ν``, the weight of the diagonal target in demonstrations (0: none).
        position_noise: Sensor noise of a position coordinate [m] (the floor's standard
            deviation).
        rotation_noise: Sensor noise of a rotation about one axis [rad].
    """

    blocks: bool = False
    prior_demos: float = 4.0
    position_noise: float = 0.001
    rotation_noise: float = float(np.deg2rad(1.0))

    @classmethod
    def full(cls) -> CovarianceEstimator:
        """Plain EM: full covariances, no shrinkage, no floor."""
        return cls(blocks=False, prior_demos=0.0, position_noise=0.0, rotation_noise=0.0)

    def floor(self, manifold: Manifold) -> np.ndarray:
        """Variance floor per tangent coordinate (time and extras: 0).  # (d,)"""
        out = np.zeros(manifold.tangent_dim)
        kinds = manifold.kinds
        for i, (kind, _a, d) in enumerate(manifold.blocks()):
            if kind == "S3":  # tangent coordinates are half rotation angles
                out[d] = (0.5 * self.rotation_noise) ** 2
            elif i == 1 and kinds[0] == "R" and d.stop - d.start == 3:
                out[d] = self.position_noise**2
        return out

    def apply(self, cov: np.ndarray, n_demos: np.ndarray, manifold: Manifold) -> np.ndarray:
        """The estimate from the weighted sample covariances of one frame.

        Args:
            cov: Weighted sample covariances, time first.  # (K, d, d)
            n_demos: Effective number of demonstrations per component.  # (K,)
            manifold: Manifold of a point (block 0 is time).

        Returns:
            The covariances to use.  # (K, d, d)
        """
        S = np.array(cov, dtype=float)
        blocks = manifold.blocks()
        if blocks[0][2] != slice(0, 1):
            raise ValueError("the first block of the manifold must be time (1 coordinate)")
        s_tt = S[:, :1, :1]  # (K, 1, 1)
        s_ot = S[:, 1:, :1]  # (K, d-1, 1)
        trend = s_ot @ np.swapaxes(s_ot, -1, -2) / np.maximum(s_tt, 1e-300)
        C = S[:, 1:, 1:] - trend  # residual about the time-varying mean  (K, d-1, d-1)
        if self.blocks and len(blocks) > 2:
            mask = np.zeros(C.shape[-2:], dtype=bool)
            for _k, _a, d in blocks[1:]:
                mask[d.start - 1 : d.stop - 1, d.start - 1 : d.stop - 1] = True
            C = np.where(mask[None], C, 0.0)
        if self.prior_demos > 0.0:
            n = np.asarray(n_demos, dtype=float)[:, None, None]
            diag = np.einsum("kii->ki", C)[:, :, None] * np.eye(C.shape[-1])
            C = (n * C + self.prior_demos * diag) / (n + self.prior_demos)
        fl = self.floor(manifold)[1:]
        idx = np.arange(fl.size)
        C[:, idx, idx] += fl
        out = S.copy()
        out[:, 1:, 1:] = C + trend
        return out
