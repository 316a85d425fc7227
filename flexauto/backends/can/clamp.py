"""Clamping commands to the module limits before any frame leaves (pure functions)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["clamp_position_target", "clamp_torque"]


def clamp_torque(
    tau: npt.ArrayLike,
    q: npt.ArrayLike,
    qd: npt.ArrayLike,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity: np.ndarray,
    torque: np.ndarray,
) -> np.ndarray:
    """Torques within ``±torque``, none pushing further past a position or velocity limit.

    Args:
        tau: Commanded torques [N m] / [N] (NaN counts as 0).  # (n,)
        q: Measured positions [rad] / [m].  # (n,)
        qd: Measured velocities [rad/s] / [m/s].  # (n,)
        lower: Lower position limits.  # (n,)
        upper: Upper position limits.  # (n,)
        velocity: Velocity limits (positive).  # (n,)
        torque: Torque limits (positive).  # (n,)

    Returns:
        The clamped torques.  # (n,)
    """
    t = np.nan_to_num(np.asarray(tau, dtype=float), nan=0.0, posinf=np.inf, neginf=-np.inf)
    t = np.clip(t, -torque, torque)
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    no_up = (q >= upper) | (qd >= velocity)
    no_down = (q <= lower) | (qd <= -velocity)
    t = np.where(no_up, np.minimum(t, 0.0), t)
    return np.where(no_down, np.maximum(t, 0.0), t)


def clamp_position_target(
    target: npt.ArrayLike,
    previous: npt.ArrayLike,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity: np.ndarray,
    period: float,
) -> np.ndarray:
    """Position targets within the limits and at most ``velocity * period`` from the last.

    Args:
        target: Requested positions (NaN: hold the previous one).  # (n,)
        previous: Targets sent last cycle.  # (n,)
        lower: Lower limits.  # (n,)
        upper: Upper limits.  # (n,)
        velocity: Velocity limits (positive).  # (n,)
        period: Control period [s].
    """
    prev = np.asarray(previous, dtype=float)
    t = np.asarray(target, dtype=float)
    t = np.where(np.isnan(t), prev, t)
    step = velocity * period
    t = np.clip(t, prev - step, prev + step)
    return np.clip(t, lower, upper)
