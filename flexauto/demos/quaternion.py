"""Unit-quaternion algebra, ``(w, x, y, z)``, vectorised over leading axes.

Shared by the demonstration preprocessing and the Riemannian model (:mod:`flexauto.pbd`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["left_matrix", "qconj", "qexp", "qlog", "qmatrix", "qmul"]


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions ``(..., 4)`` (w first), broadcasting."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion).  # (..., 4)"""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def qlog(u: np.ndarray) -> np.ndarray:
    """Logarithm of unit quaternions ``(..., 4)`` -> ``(..., 3)`` [half rotation vector].

    ``u`` and ``-u`` give the same result (``|result| <= pi/2``), except on the cut locus
    (rotations by exactly pi, ``w = ±0``), where both ``±v·pi/2`` are logarithms.
    """
    w = u[..., :1]
    v = np.where(np.signbit(w), -u[..., 1:], u[..., 1:])
    s = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
    theta = np.arctan2(s, np.abs(w))
    safe = s > 1e-12
    return v * np.where(safe, theta / np.where(safe, s, 1.0), 1.0)


def left_matrix(q: np.ndarray) -> np.ndarray:
    """Matrices ``M (..., 4, 4)`` with ``q ⊗ p = M @ p``."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([w, -x, -y, -z], axis=-1),
            np.stack([x, w, -z, y], axis=-1),
            np.stack([y, z, w, -x], axis=-1),
            np.stack([z, -y, x, w], axis=-1),
        ],
        axis=-2,
    )


def qexp(w: np.ndarray) -> np.ndarray:
    """Exponential of pure quaternions ``(..., 3)`` -> unit quaternions ``(..., 4)``."""
    theta = np.linalg.norm(w, axis=-1, keepdims=True)
    sinc = np.where(theta > 1e-12, np.sin(theta) / np.where(theta > 1e-12, theta, 1.0), 1.0)
    return np.concatenate([np.cos(theta), w * sinc], axis=-1)


def qmatrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions.  # (..., 4) -> (..., 3, 3)"""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )
