"""Product manifolds of Euclidean spaces and unit quaternions (S^3).

A point is one flat ambient vector, e.g. ``[t, x, y, z, qw, qx, qy, qz, grip]`` (9 numbers), and
its tangent vectors have one coordinate per degree of freedom, e.g. ``[t, x, y, z, r1, r2, r3,
grip]`` (8 numbers). Tangent coordinates of S^3 at ``g`` use the basis ``g ⊗ (0, e_i)``, so the
coordinates ``w`` of ``Log_g(x)`` are half the rotation vector of ``g* ⊗ x`` expressed in the
body axes of ``g``: ``x = g ⊗ exp(w)``. Quaternions are treated as rotations: ``x`` and ``-x``
give the same logarithm (the shorter geodesic is taken).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexauto.geometry import left_matrix, qconj, qexp, qlog, qmul

__all__ = ["Manifold", "sphere_transport"]


def sphere_transport(g: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Parallel transport of S^3 tangent coordinates from ``g`` to ``h`` along the geodesic.

    Args:
        g: Start quaternions.  # (..., 4)
        h: End quaternions (the hemisphere of ``g`` is used).  # (..., 4)

    Returns:
        Matrices ``M`` with ``w_h = M @ w_g``.  # (..., 3, 3)
    """
    # In the ambient space the transport is v -> v - <h, v> (g + h) / (1 + <g, h>). With the
    # bases E(g) = [g ⊗ e_i] this becomes, for r = (w, u) = h* ⊗ g (w >= 0 after choosing the
    # hemisphere of h): M = E(h)ᵀ P E(g) = w I + [u]x + u uᵀ / (1 + w).
    r = qmul(qconj(h), g)
    r = np.where(r[..., :1] < 0.0, -r, r)
    w, u = r[..., 0, None, None], r[..., 1:]
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    zero = np.zeros_like(ux)
    skew = np.stack(
        [
            np.stack([zero, -uz, uy], -1),
            np.stack([uz, zero, -ux], -1),
            np.stack([-uy, ux, zero], -1),
        ],
        axis=-2,
    )
    return w * np.eye(3) + skew + u[..., :, None] * u[..., None, :] / (1.0 + w)


@dataclass(frozen=True)
class Manifold:
    """A product of Euclidean blocks and S^3 blocks, in a fixed order.

    Attributes:
        kinds: One entry per block, ``"R"`` (Euclidean) or ``"S3"`` (unit quaternion).
        sizes: Ambient size of each block (4 for ``"S3"``).
    """

    kinds: tuple[str, ...]
    sizes: tuple[int, ...]

    @classmethod
    def pose(cls, n_extra: int = 0, time: bool = True) -> Manifold:
        """``[time] x R^3 x S^3 [x R^n_extra]``."""
        kinds = (("R",) if time else ()) + ("R", "S3") + (("R",) if n_extra else ())
        sizes = ((1,) if time else ()) + (3, 4) + ((n_extra,) if n_extra else ())
        return cls(kinds, sizes)

    @classmethod
    def euclidean(cls, *sizes: int) -> Manifold:
        """A product of Euclidean blocks of the given sizes."""
        return cls(("R",) * len(sizes), tuple(sizes))

    @property
    def ambient_dim(self) -> int:
        return sum(self.sizes)

    @property
    def tangent_dim(self) -> int:
        return sum(3 if k == "S3" else n for k, n in zip(self.kinds, self.sizes, strict=True))

    def blocks(self) -> list[tuple[str, slice, slice]]:
        """``(kind, ambient slice, tangent slice)`` of every block."""
        out, a, d = [], 0, 0
        for kind, n in zip(self.kinds, self.sizes, strict=True):
            m = 3 if kind == "S3" else n
            out.append((kind, slice(a, a + n), slice(d, d + m)))
            a, d = a + n, d + m
        return out

    def split(self, first: int) -> tuple[Manifold, Manifold]:
        """The manifolds of the first ``first`` blocks and of the remaining ones."""
        return (
            Manifold(self.kinds[:first], self.sizes[:first]),
            Manifold(self.kinds[first:], self.sizes[first:]),
        )

    def log(self, base: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Logarithmic map ``Log_base(x)``, broadcasting.  # (..., A) -> (..., d)"""
        shape = np.broadcast_shapes(base.shape, x.shape)[:-1]
        out = np.empty((*shape, self.tangent_dim))
        for kind, a, d in self.blocks():
            if kind == "S3":
                out[..., d] = qlog(qmul(qconj(base[..., a]), x[..., a]))
            else:
                out[..., d] = x[..., a] - base[..., a]
        return out

    def exp(self, base: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Exponential map ``Exp_base(v)``, broadcasting.  # (..., d) -> (..., A)"""
        shape = np.broadcast_shapes(base.shape[:-1], v.shape[:-1])
        out = np.empty((*shape, self.ambient_dim))
        for kind, a, d in self.blocks():
            if kind == "S3":
                out[..., a] = qmul(base[..., a], qexp(v[..., d]))
            else:
                out[..., a] = base[..., a] + v[..., d]
        return out

    def transport(self, g: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Parallel transport matrices from the tangent space at ``g`` to that at ``h``.

        Returns:
            Block-diagonal matrices, identity on the Euclidean blocks.  # (..., d, d)
        """
        shape = np.broadcast_shapes(g.shape, h.shape)[:-1]
        P = np.zeros((*shape, self.tangent_dim, self.tangent_dim))
        for kind, a, d in self.blocks():
            if kind == "S3":
                P[..., d, d] = sphere_transport(g[..., a], h[..., a])
            else:
                idx = np.arange(d.start, d.stop)
                P[..., idx, idx] = 1.0
        return P

    def log_all(self, means: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``Log_{means[k]}(x[n])`` for every pair, faster than :meth:`log`.  # (K, N, d)

        Args:
            means: Base points.  # (K, A)
            x: Points.  # (N, A)
        """
        K, N = means.shape[0], x.shape[0]
        out = np.empty((K, N, self.tangent_dim))
        for kind, a, d in self.blocks():
            if kind == "S3":
                M = left_matrix(qconj(means[:, a]))  # (K, 4, 4)
                rel = np.swapaxes(M @ x[:, a].T, 1, 2)  # (K, N, 4)
                out[..., d] = qlog(rel)
            else:
                out[..., d] = x[None, :, a] - means[:, None, a]
        return out

    def has_sphere(self) -> bool:
        return "S3" in self.kinds

    def mean(self, x: np.ndarray, w: np.ndarray, init: np.ndarray, iters: int = 10) -> np.ndarray:
        """Weighted Karcher means of the points for several weight vectors.

        Args:
            x: Points.  # (N, A)
            w: Weights, each row summing to one.  # (K, N)
            init: Starting means.  # (K, A)
            iters: Most Gauss-Newton steps (Euclidean blocks are exact in one).

        Returns:
            The means.  # (K, A)
        """
        mu = np.array(init, dtype=float)
        for kind, a, _d in self.blocks():
            if kind == "R":
                mu[:, a] = w @ x[:, a]
        if not self.has_sphere():
            return mu
        for _ in range(iters):
            step = np.zeros((mu.shape[0], self.tangent_dim))
            for kind, a, d in self.blocks():
                if kind == "S3":
                    L = qlog(qmul(qconj(mu[:, None, a]), x[None, :, a]))  # (K, N, 3)
                    step[:, d] = np.einsum("kn,knj->kj", w, L)
                    mu[:, a] = qmul(mu[:, a], qexp(step[:, d]))
            if np.max(np.abs(step)) < 1e-12:
                break
        return mu
