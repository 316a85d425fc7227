"""The time law a run executes: run time -> the task's own time.

Synthesis ranks an assembly by the duration of its time-optimal scaling; ``best/`` stores
that scaling as ``joint_trajectory.npz`` (``t``, ``task_time``: the task's own time at each
sample, ``task_span``, ``q_start``). :class:`TimeLaw` reads it and re-times a task trajectory
with it, so the CLIK tracks the same poses on the same schedule the ranking measured (a
trajectory of another duration for the same task is mapped through its phase
``(task_time − t0) / (t1 − t0)``). :meth:`TimeLaw.uniform` is the plain law ``t = k τ``.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.interpolate import CubicSpline, PchipInterpolator

from flexauto.errors import ControlError
from flexauto.files import float_array, increasing_time, load_npz

__all__ = ["MATCH_TOLERANCE", "TimeLaw", "ranked_time_law"]

MATCH_TOLERANCE = 5e-3  # [m]: a trajectory this close to the synthesised poses is their task


@dataclass(frozen=True, eq=False)
class TimeLaw:
    """A monotone map from run time to task phase.

    Attributes:
        t: Run time from the task's start [s].  # (N,)
        phase: Task phase in [0, 1] at each ``t`` (0: first pose, 1: last).  # (N,)
        q_start: Robot configuration at the first pose the law was ranked with (model order,
            tool joints included), or None.  # (nq,)
        source: Where the law comes from (for run.json).
        sample_phase: Phases of the poses synthesis sampled (to recognise its task).  # (S,)
        sample_position: Their tcp positions [m].  # (S, 3)
        q: The ranked joint path at each ``t`` (model order), or None.  # (N, nq)
        qd: Its joint velocities [rad/s], or None (a file without ``qd``).  # (N, nq)
        qdd: Its joint accelerations [rad/s²], or None.  # (N, nq)
    """

    t: np.ndarray
    phase: np.ndarray
    q_start: np.ndarray | None = None
    source: str = "task"
    sample_phase: np.ndarray | None = None
    sample_position: np.ndarray | None = None
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None

    @classmethod
    def uniform(cls, duration: float) -> TimeLaw:
        """The task's own timing stretched to ``duration`` [s]."""
        return cls(np.array([0.0, duration]), np.array([0.0, 1.0]), None, "task")

    @classmethod
    def from_joint_trajectory(cls, source: Path | str | Mapping[str, Any]) -> TimeLaw:
        """The time law of a synthesis' ``joint_trajectory.npz`` (a path or its arrays).

        Raises:
            ControlError: Unreadable file or no ``task_time`` (written by an older synthesis).
        """
        where = str(source) if isinstance(source, str | Path) else "joint trajectory"
        if isinstance(source, str | Path):
            data = load_npz(source, ControlError)
        else:
            data = {k: np.asarray(v) for k, v in source.items()}
        missing = [k for k in ("t", "task_time", "task_span", "q") if k not in data]
        if missing:
            raise ControlError(
                f"{where}: no {missing}; re-run `flexauto synthesize` to write the time law"
            )
        t = increasing_time(data["t"], f"{where}: t", ControlError)
        tt = float_array(data["task_time"], f"{where}: task_time", ControlError, shape=t.shape)
        t0, t1 = float_array(data["task_span"], f"{where}: task_span", ControlError, shape=(2,))
        float_array(data["q"], f"{where}: q", ControlError, shape=(t.size, None))
        if not t1 > t0:
            raise ControlError(f"{where}: task_span [{t0}, {t1}] must increase")
        phase = np.clip((np.maximum.accumulate(tt) - t0) / (t1 - t0), 0.0, 1.0)
        sp = sx = None
        if "sample_time" in data and "sample_position" in data:
            st = float_array(data["sample_time"], f"{where}: sample_time", ControlError,
                             shape=(None,))  # fmt: skip
            sp = (st - t0) / (t1 - t0)
            sx = float_array(data["sample_position"], f"{where}: sample_position", ControlError,
                             shape=(st.size, 3))  # fmt: skip
        q = data["q"].astype(float)
        qd = qdd = None
        if "qd" in data and "qdd" in data:  # what the dynamics stage verified the path with
            qd = float_array(data["qd"], f"{where}: qd", ControlError, shape=q.shape)
            qdd = float_array(data["qdd"], f"{where}: qdd", ControlError, shape=q.shape)
        return cls(t - t[0], phase, q[0], where, sp, sx, q, qd, qdd)

    def mismatch(self, t: npt.ArrayLike, position: npt.ArrayLike) -> float:
        """Largest distance between the poses synthesis sampled and a task trajectory's
        positions at the same phases [m] (0 when the law holds no samples)."""
        if self.sample_phase is None or self.sample_position is None:
            return 0.0
        t = np.asarray(t, dtype=float)
        at = t[0] + self.sample_phase * (t[-1] - t[0])
        here = CubicSpline(t, np.asarray(position, dtype=float), axis=0)(at)
        return float(np.max(np.linalg.norm(here - self.sample_position, axis=1)))

    @property
    def duration(self) -> float:
        """Run duration of the task [s]."""
        return float(self.t[-1])

    def stretched(self, factor: float) -> TimeLaw:
        """The same law ``factor`` times slower (its joint velocities and accelerations
        ``factor`` and ``factor²`` times smaller)."""
        qd = None if self.qd is None else self.qd / factor
        qdd = None if self.qdd is None else self.qdd / factor**2
        return replace(self, t=self.t * factor, qd=qd, qdd=qdd)

    def joint_path(self, t: npt.ArrayLike) -> np.ndarray | None:
        """The ranked joint path at run times ``t`` [s] (None: the law has none).  # (N, nq)"""
        if self.q is None:
            return None
        t = np.asarray(t, dtype=float)
        return np.column_stack([np.interp(t, self.t, col) for col in self.q.T])

    def apply(
        self,
        t: npt.ArrayLike,
        position: npt.ArrayLike,
        quaternion: npt.ArrayLike,
        signals: Mapping[str, npt.ArrayLike] | None = None,
        dt: float = 0.004,
        smooth: Collection[str] = (),
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Re-time task samples ``t (T,), position (T, 3), quaternion (T, 4)`` (and signals
        ``(T,)``: linearly, those named in ``smooth`` shape-preserving and C1 by PCHIP) with
        this law, sampled every ``dt`` [s] of run time.

        Returns:
            Run time ``(N,)``, positions ``(N, 3)``, unit quaternions ``(N, 4)`` and signals.
        """
        t = np.asarray(t, dtype=float)
        P = np.asarray(position, dtype=float)
        Q = np.array(quaternion, dtype=float)
        for k in range(1, len(Q)):
            if Q[k] @ Q[k - 1] < 0:
                Q[k] = -Q[k]
        grid = np.arange(0.0, self.duration, dt)
        grid = np.append(grid, self.duration) if self.duration - grid[-1] > 1e-9 else grid
        tau = t[0] + np.interp(grid, self.t, self.phase) * (t[-1] - t[0])
        pos = CubicSpline(t, P, axis=0)(tau)
        quat = CubicSpline(t, Q, axis=0)(tau)
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        sig = {}
        for n, v in (signals or {}).items():
            v = np.asarray(v, dtype=float)
            # PCHIP is shape-preserving and C1: a press depth linear between samples has kinks
            # that become acceleration spikes in the reference
            sig[n] = PchipInterpolator(t, v)(tau) if n in smooth else np.interp(tau, t, v)
        return grid, pos, quat, sig

    def __repr__(self) -> str:
        return f"TimeLaw(duration={self.duration:.3f} s, samples={self.t.size}, {self.source!r})"


def ranked_time_law(
    robot_dir: Path | str, t: npt.ArrayLike, position: npt.ArrayLike
) -> tuple[TimeLaw | None, str]:
    """The time law synthesis ranked for the robot in ``robot_dir`` (its
    ``joint_trajectory.npz``), if the task trajectory ``t (T,), position (T, 3)`` is the task
    it was ranked for; else None and why not.

    Raises:
        ControlError: The file exists but cannot be read.
    """
    path = Path(robot_dir) / "joint_trajectory.npz"
    if not path.is_file():
        return None, f"{robot_dir} has no joint_trajectory.npz (not a synthesis' best/)"
    law = TimeLaw.from_joint_trajectory(path)
    off = law.mismatch(t, position)
    if off > MATCH_TOLERANCE:
        return None, (
            f"the task differs from the one synthesised for {robot_dir} by {off * 1e3:.1f} mm "
            f"(> {MATCH_TOLERANCE * 1e3:g} mm)"
        )
    return law, ""
