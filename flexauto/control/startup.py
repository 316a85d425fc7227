"""The start-up motion: a joint-space point-to-point profile from rest to the first pose.

A quintic (minimum-jerk) blend ``q(s) = q_0 + (q_1 − q_0)(10 s³ − 15 s⁴ + 6 s⁵)``, ``s = t/T``,
starts and ends at rest with zero acceleration. Its peak velocity is ``1.875 |Δ| / T`` and
its peak acceleration ``5.7735 |Δ| / T²``, so ``T`` follows from each joint's limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["PointToPoint"]

_PEAK_VEL = 1.875
_PEAK_ACC = 5.773502691896258  # 10 / sqrt(3)


@dataclass(frozen=True, eq=False)
class PointToPoint:
    """A quintic joint-space motion.

    Attributes:
        q0: Start [rad].  # (n,)
        q1: Goal [rad].  # (n,)
        duration: ``T`` [s].
    """

    q0: np.ndarray
    q1: np.ndarray
    duration: float

    @classmethod
    def within_limits(
        cls,
        q0: npt.ArrayLike,
        q1: npt.ArrayLike,
        velocity: npt.ArrayLike,
        acceleration: npt.ArrayLike,
        scale: float = 0.5,
        min_duration: float = 0.5,
    ) -> PointToPoint:
        """The fastest quintic within ``scale`` times the velocity [rad/s] and acceleration
        [rad/s²] limits of every joint (at least ``min_duration`` [s])."""
        q0 = np.asarray(q0, dtype=float)
        q1 = np.asarray(q1, dtype=float)
        delta = np.abs(q1 - q0)
        v = scale * np.asarray(velocity, dtype=float)
        a = scale * np.asarray(acceleration, dtype=float)
        T = max(
            float(np.max(_PEAK_VEL * delta / v, initial=0.0)),
            float(np.sqrt(np.max(_PEAK_ACC * delta / a, initial=0.0))),
            min_duration,
        )
        return cls(q0, q1, T)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, q̇, q̈)`` at time ``t`` [s] (held at the goal after ``T``).  # each (n,)"""
        T = self.duration
        s = min(max(t / T, 0.0), 1.0)
        h = s**3 * (10 - 15 * s + 6 * s * s)
        hd = 30 * s * s * (1 - s) ** 2 / T
        hdd = 60 * s * (1 - s) * (1 - 2 * s) / T**2
        d = self.q1 - self.q0
        return self.q0 + h * d, hd * d, hdd * d

    def __repr__(self) -> str:
        return f"PointToPoint(joints={self.q0.size}, duration={self.duration:.3f} s)"
