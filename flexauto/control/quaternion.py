"""Unit quaternions ``(w, x, y, z)`` for the CLIK: product and the paper's error ``e_o``."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["orientation_error", "quat_mul"]


def quat_mul(a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """Hamilton product of quaternions ``(w, x, y, z)``.  # (4,)"""
    aw, ax, ay, az = np.asarray(a, dtype=float)
    bw, bx, by, bz = np.asarray(b, dtype=float)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def orientation_error(quat_ref: npt.ArrayLike, quat_fk: npt.ArrayLike) -> np.ndarray:
    """The paper's ``e_o = η_fk ε_r − η_r ε_fk − S(ε_r) ε_fk`` (world axes).  # (3,)

    The sign is chosen for the shorter rotation (``o_r`` and ``−o_r`` are the same pose).
    """
    qr = np.asarray(quat_ref, dtype=float)
    qf = np.asarray(quat_fk, dtype=float)
    if float(qr @ qf) < 0.0:
        qr = -qr
    eta_r, rx, ry, rz = qr
    eta_f, fx, fy, fz = qf
    # S(ε_r) ε_f = ε_r × ε_f, written out (np.cross costs more than the rest of e_o)
    return np.array(
        [
            eta_f * rx - eta_r * fx - (ry * fz - rz * fy),
            eta_f * ry - eta_r * fy - (rz * fx - rx * fz),
            eta_f * rz - eta_r * fz - (rx * fy - ry * fx),
        ]
    )
