"""Rigid-body transforms shared by every stage.

:class:`SE3` is a small immutable value on top of numpy (no scipy: every stage imports this
module); quaternions are always ``(w, x, y, z)`` (MuJoCo and the demonstration files use this
order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "SE3",
    "left_matrix",
    "matrix_to_quat",
    "orientation_error",
    "qconj",
    "qexp",
    "qlog",
    "qmatrix",
    "qmul",
    "quat_to_matrix",
    "rot_x",
    "rot_z",
]


# -- unit-quaternion algebra, (w, x, y, z), vectorised over leading axes --------------------


def qmul(a: npt.ArrayLike, b: npt.ArrayLike) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of quaternions ``(..., 4)`` (w first), broadcasting."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def qconj(q: npt.ArrayLike) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion).  # (..., 4)"""
    return np.asarray(q, dtype=float) * np.array([1.0, -1.0, -1.0, -1.0])


def qlog(u: npt.ArrayLike) -> np.ndarray:
    """Logarithm of unit quaternions ``(..., 4)`` -> ``(..., 3)`` [half rotation vector].

    ``u`` and ``-u`` give the same result (``|result| <= pi/2``), except on the cut locus
    (rotations by exactly pi, ``w = ±0``), where both ``±v·pi/2`` are logarithms.
    """
    u = np.asarray(u, dtype=float)
    w = u[..., :1]
    v = np.where(np.signbit(w), -u[..., 1:], u[..., 1:])
    s = np.sqrt(np.sum(v * v, axis=-1, keepdims=True))
    theta = np.arctan2(s, np.abs(w))
    safe = s > 1e-12
    return v * np.where(safe, theta / np.where(safe, s, 1.0), 1.0)


def qexp(w: npt.ArrayLike) -> np.ndarray:
    """Exponential of pure quaternions ``(..., 3)`` -> unit quaternions ``(..., 4)``."""
    w = np.asarray(w, dtype=float)
    theta = np.linalg.norm(w, axis=-1, keepdims=True)
    sinc = np.where(theta > 1e-12, np.sin(theta) / np.where(theta > 1e-12, theta, 1.0), 1.0)
    return np.concatenate([np.cos(theta), w * sinc], axis=-1)


def left_matrix(q: npt.ArrayLike) -> np.ndarray:
    """Matrices ``M (..., 4, 4)`` with ``q ⊗ p = M @ p``."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([w, -x, -y, -z], axis=-1),
            np.stack([x, w, -z, y], axis=-1),
            np.stack([y, z, w, -x], axis=-1),
            np.stack([z, -y, x, w], axis=-1),
        ],
        axis=-2,
    )


def qmatrix(q: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices of unit quaternions.  # (..., 4) -> (..., 3, 3)"""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def orientation_error(quat_ref: npt.ArrayLike, quat_fk: npt.ArrayLike) -> np.ndarray:
    """The paper's ``e_o = η_fk ε_r − η_r ε_fk − S(ε_r) ε_fk`` (world axes).  # (3,)

    The vector part of ``quat_ref ⊗ conj(quat_fk)`` (for unit quaternions), with the sign
    chosen for the shorter rotation (``o_r`` and ``−o_r`` are the same pose). Written out
    for single quaternions ``(4,)``: the CLIK calls it every tick.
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


# -- rotation matrices and rigid transforms ------------------------------------------------


def quat_to_matrix(q: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix of a quaternion ``(w, x, y, z)`` (normalised first).  # (3, 3)"""
    q = np.asarray(q, dtype=float)
    return qmatrix(q / np.linalg.norm(q))


def matrix_to_quat(R: npt.ArrayLike) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix.  # (4,)

    Shepperd's method: the largest of ``w, x, y, z`` is taken from the diagonal, the others
    from the off-diagonal sums, so no branch divides by a small number.
    """
    m = np.asarray(R, dtype=float).reshape(3, 3)
    t = np.trace(m)
    d = np.array([t, m[0, 0], m[1, 1], m[2, 2]])
    k = int(np.argmax(d))
    if k == 0:
        r = np.sqrt(1.0 + t)
        q = np.array([r, (m[2, 1] - m[1, 2]) / r, (m[0, 2] - m[2, 0]) / r,
                      (m[1, 0] - m[0, 1]) / r])  # fmt: skip
    else:
        i, j, n = k - 1, k % 3, (k + 1) % 3
        r = np.sqrt(1.0 + 2.0 * m[i, i] - t)
        q = np.empty(4)
        q[0] = (m[n, j] - m[j, n]) / r
        q[1 + i] = r
        q[1 + j] = (m[j, i] + m[i, j]) / r
        q[1 + n] = (m[n, i] + m[i, n]) / r
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix about x by ``angle`` [rad].  # (3, 3)"""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix about z by ``angle`` [rad].  # (3, 3)"""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class SE3:
    """A rigid transform ``x_parent = rotation @ x_child + translation``.

    Attributes:
        rotation: Rotation matrix.  # (3, 3)
        translation: Translation [m].  # (3,)
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        R = np.array(self.rotation, dtype=float).reshape(3, 3)
        p = np.array(self.translation, dtype=float).reshape(3)
        R.setflags(write=False)
        p.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", p)

    @classmethod
    def from_owned(cls, rotation: np.ndarray, translation: np.ndarray) -> SE3:
        """From float arrays the caller hands over, neither copied, reshaped nor checked:
        the fast path of forward kinematics. The caller guarantees float64 of shapes (3, 3)
        and (3,) that nothing else references. Unlike the checked constructor the arrays are
        not flagged read-only (in a loop that flag costs several times the rest)."""
        T = object.__new__(cls)
        T.__dict__.update(rotation=rotation, translation=translation)  # (frozen: no setattr)
        return T

    @classmethod
    def identity(cls) -> SE3:
        """The identity transform."""
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_matrix(cls, T: npt.ArrayLike) -> SE3:
        """From a homogeneous matrix.  # (4, 4)"""
        M = np.asarray(T, dtype=float)
        return cls(M[:3, :3], M[:3, 3])

    @classmethod
    def from_pos_quat(cls, pos: npt.ArrayLike, quat: npt.ArrayLike) -> SE3:
        """From a position [m] and a quaternion ``(w, x, y, z)``."""
        q = np.asarray(quat, dtype=float)
        return cls(quat_to_matrix(q / np.linalg.norm(q)), np.asarray(pos, dtype=float))

    @classmethod
    def from_translation(cls, pos: npt.ArrayLike) -> SE3:
        """A pure translation [m]."""
        return cls(np.eye(3), np.asarray(pos, dtype=float))

    @classmethod
    def from_rotation(cls, R: npt.ArrayLike) -> SE3:
        """A pure rotation."""
        return cls(np.asarray(R, dtype=float), np.zeros(3))

    @property
    def quaternion(self) -> np.ndarray:
        """Rotation as ``(w, x, y, z)`` with ``w >= 0``.  # (4,)"""
        return matrix_to_quat(self.rotation)

    def as_matrix(self) -> np.ndarray:
        """Homogeneous matrix.  # (4, 4)"""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    def inverse(self) -> SE3:
        """The inverse transform."""
        Rt = self.rotation.T
        return SE3(Rt, -Rt @ self.translation)

    def __matmul__(self, other: SE3) -> SE3:
        return SE3(
            self.rotation @ other.rotation, self.rotation @ other.translation + self.translation
        )

    def apply(self, points: npt.ArrayLike) -> np.ndarray:
        """Transform points ``(..., 3)`` from the child into the parent frame."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    def is_close(self, other: SE3, tol: float = 1e-9) -> bool:
        """Whether both parts agree within ``tol`` (rotation entries, translation [m])."""
        return bool(
            np.allclose(self.rotation, other.rotation, atol=tol, rtol=0)
            and np.allclose(self.translation, other.translation, atol=tol, rtol=0)
        )

    def __repr__(self) -> str:
        p = np.array2string(self.translation, precision=4, suppress_small=True)
        q = np.array2string(self.quaternion, precision=4, suppress_small=True)
        return f"SE3(translation={p}, quaternion_wxyz={q})"
