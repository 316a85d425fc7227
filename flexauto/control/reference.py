"""The task-space reference, resampled once onto the control grid.

A ``traj.npz`` holds poses at its own rate; the CLIK needs ``p_r, ṗ_r, p̈_r, o_r, ω_r,
ω̇_r`` every control period. Positions are interpolated with a cubic spline (``not-a-knot``)
and differentiated analytically; quaternions (made sign-continuous) with a cubic spline of
their components, re-normalised, with ``ω = 2 vec(ȯ ⊗ o*)`` (world axes) and ``ω̇`` by
central differences on the grid. Extra signals (``grip``, the contact weight) are
interpolated linearly.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline

from flexauto.errors import ControlError
from flexauto.geometry import SE3
from flexauto.pbd.traj_file import read_traj

__all__ = ["RefSample", "TaskReference", "load_traj", "trajectory_arrays", "trajectory_frames"]


class RefSample(NamedTuple):
    """The reference at one control tick (world axes)."""

    p: np.ndarray  # (3,) [m]
    v: np.ndarray  # (3,) [m/s]
    a: np.ndarray  # (3,) [m/s²]
    quat: np.ndarray  # (4,) w first
    w: np.ndarray  # (3,) [rad/s]
    wd: np.ndarray  # (3,) [rad/s²]


def load_traj(path: Path | str) -> dict[str, np.ndarray]:
    """Read a ``traj.npz`` (``t, position, quaternion`` required; extras kept).

    Raises:
        ControlError: Anything :func:`flexauto.pbd.traj_file.read_traj` refuses (unreadable,
            missing arrays, shapes, NaN/inf, time not increasing, zero quaternions).
    """
    data = read_traj(path, ControlError)
    return data


@dataclass(frozen=True, eq=False)
class TaskReference:
    """Task-space reference on the control grid ``t = t0 + k dt``.

    Attributes:
        t: Time from the start of the task [s].  # (K,)
        p, v, a: Position [m], velocity [m/s], acceleration [m/s²].  # (K, 3)
        quat: Orientation, unit, w first.  # (K, 4)
        w, wd: Angular velocity [rad/s] and acceleration [rad/s²].  # (K, 3)
        signals: Extra signals by name (``grip``, ``contact``).  # each (K,)
        dt: Control period [s].
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    quat: np.ndarray
    w: np.ndarray
    wd: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    dt: float = 0.002

    @classmethod
    def from_arrays(
        cls,
        t: npt.ArrayLike,
        position: npt.ArrayLike,
        quaternion: npt.ArrayLike,
        dt: float = 0.002,
        signals: Mapping[str, npt.ArrayLike] | None = None,
    ) -> TaskReference:
        """Resample poses ``(t (T,), position (T, 3), quaternion (T, 4))`` onto the grid."""
        t = np.asarray(t, dtype=float)
        P = np.asarray(position, dtype=float)
        Q = np.array(quaternion, dtype=float)
        if t.ndim != 1 or t.size < 4 or np.any(np.diff(t) <= 0):
            raise ControlError(
                f"reference time must be strictly increasing with >= 4 samples (got {t.size})"
            )
        norms = np.linalg.norm(Q, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-3):
            raise ControlError("reference quaternions must be unit quaternions (w, x, y, z)")
        Q /= norms[:, None]
        for k in range(1, len(Q)):
            if Q[k] @ Q[k - 1] < 0:
                Q[k] = -Q[k]
        grid = np.arange(0.0, t[-1] - t[0] + 0.5 * dt, dt)
        tt = grid + t[0]
        ps = CubicSpline(t, P, axis=0)
        qs = CubicSpline(t, Q, axis=0)
        q = qs(tt)
        qn = np.linalg.norm(q, axis=1, keepdims=True)
        dq = qs(tt, 1)
        qhat = q / qn
        dqhat = dq / qn - qhat * np.sum(qhat * dq / qn, axis=1, keepdims=True)
        w = 2.0 * _vec_mul_conj(dqhat, qhat)
        wd = np.gradient(w, dt, axis=0)
        sig = {
            name: np.interp(tt, t, np.asarray(values, dtype=float))
            for name, values in (signals or {}).items()
        }
        return cls(grid, ps(tt), ps(tt, 1), ps(tt, 2), qhat, w, wd, sig, dt)

    @classmethod
    def from_npz(cls, path: Path | str, dt: float = 0.002) -> TaskReference:
        """From a ``traj.npz`` (``grip`` is kept as a signal when present)."""
        data = load_traj(path)
        signals = {"grip": data["grip"]} if "grip" in data else {}
        return cls.from_arrays(data["t"], data["position"], data["quaternion"], dt, signals)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return float(self.t[-1])

    def sample(self, k: int) -> RefSample:
        """The reference at tick ``k`` (held at the last sample after the end)."""
        k = min(max(k, 0), len(self.t) - 1)
        return RefSample(self.p[k], self.v[k], self.a[k], self.quat[k], self.w[k], self.wd[k])

    def signal(self, name: str, k: int, default: float = 0.0) -> float:
        """Signal ``name`` at tick ``k`` (``default`` when absent)."""
        values = self.signals.get(name)
        if values is None:
            return default
        return float(values[min(max(k, 0), values.size - 1)])

    def __repr__(self) -> str:
        return (
            f"TaskReference(ticks={len(self)}, duration={self.duration:.3f} s, "
            f"dt={self.dt:g} s, signals={list(self.signals)})"
        )


def _vec_mul_conj(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Vector part of ``a ⊗ b*`` row-wise for quaternions (w, x, y, z).  # (K, 3)"""
    aw, av = a[:, :1], a[:, 1:]
    bw, bv = b[:, :1], b[:, 1:]
    return -aw * bv + bw * av - np.cross(av, bv)


def trajectory_arrays(trajectory: Any) -> dict[str, Any]:
    """The arrays of a ``traj.npz`` path, a mapping of its arrays or a ``TaskTrajectory``."""
    if isinstance(trajectory, str | Path):
        return load_traj(trajectory)
    if isinstance(trajectory, Mapping):
        return dict(trajectory)
    data = {k: getattr(trajectory, k) for k in ("t", "position", "quaternion")}
    data.update(getattr(trajectory, "extras", {}))
    data["frames_json"] = getattr(trajectory, "frames_json", '{"frames": {}}')
    return data


def trajectory_frames(data: Mapping[str, Any]) -> dict[str, SE3]:
    """The task frames a trajectory was reproduced for (its ``frames_json``; may be empty)."""
    raw = data.get("frames_json")
    if raw is None:
        return {}
    doc = json.loads(str(raw)).get("frames", {})
    return {n: SE3.from_pos_quat(f["position"], f["quaternion"]) for n, f in doc.items()}
