"""Preprocessing of one demonstration: quaternion hemisphere, trimming, time rescaling.

The paper cut the idle data at the start and end of each demonstration by hand and rescaled
time linearly to [0, 1]; here the cut is found from a motion threshold on the smoothed speed
(overridable with explicit bounds) and the rescaled demonstration is resampled uniformly.
"""

from __future__ import annotations

import numpy as np

from flexauto.errors import DemoError
from flexauto.geometry import qconj, qexp, qlog, qmul

__all__ = ["align_sign", "motion_bounds", "resample", "sign_continuous"]


def sign_continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternions ``(N, 4)`` so that successive ones have a positive dot product."""
    dots = np.sum(q[1:] * q[:-1], axis=1)
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return q * flips[:, None]


def align_sign(q: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Flip a whole sign-continuous sequence ``(N, 4)`` if its first element is far from
    ``reference (4,)``."""
    return -q if float(np.dot(q[0], reference)) < 0.0 else q


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    k = np.ones(n) / n
    pad = np.pad(x, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, k, mode="valid")


def motion_bounds(
    t: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    rel_threshold: float = 0.05,
    window: float = 0.2,
    angular_scale: float = 0.1,
    margin: float = 0.2,
) -> tuple[float, float]:
    """First and last time [s] the tool moves, from a threshold on the smoothed speed.

    Args:
        t: Times [s].  # (N,)
        position: Positions [m].  # (N, 3)
        quaternion: Sign-continuous unit quaternions.  # (N, 4)
        rel_threshold: Threshold as a fraction of the peak smoothed speed.
        window: Moving-average window [s] (removes tremor at 8-12 Hz).
        angular_scale: Metres per radian when adding angular to linear speed.
        margin: Rest kept before the first and after the last motion [s], so that the
            trimmed demonstration starts and ends at rest.

    Returns:
        ``(t0, t1)``; the whole range when the tool never exceeds the threshold.
    """
    dt = np.diff(t)[:, None]
    vel = np.diff(position, axis=0) / dt  # (N-1, 3)
    omega = 2.0 * qlog(qmul(qconj(quaternion[:-1]), quaternion[1:])) / dt  # (N-1, 3)
    n = max(1, round(window / float(np.median(dt))))
    # smooth the velocity vectors (twice: a triangular window) before taking norms, so that
    # tremor averages out instead of being rectified
    vel = np.column_stack([_smooth(_smooth(vel[:, i], n), n) for i in range(3)])
    omega = np.column_stack([_smooth(_smooth(omega[:, i], n), n) for i in range(3)])
    speed = np.linalg.norm(vel, axis=1) + angular_scale * np.linalg.norm(omega, axis=1)
    if speed.size > 2 * n + 1:  # the edge padding repeats unsmoothed samples: hold the ends
        speed[:n], speed[-n:] = speed[n], speed[-n - 1]
    moving = np.flatnonzero(speed > rel_threshold * speed.max())
    if moving.size == 0:
        return float(t[0]), float(t[-1])
    t0, t1 = float(t[moving[0]]), float(t[min(moving[-1] + 1, t.size - 1)])
    return max(float(t[0]), t0 - margin), min(float(t[-1]), t1 + margin)


def resample(
    t: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    extras: np.ndarray,
    bounds: tuple[float, float],
    samples: int,
    source: str = "",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cut to ``bounds`` [s], rescale time to [0, 1] and resample uniformly.

    Positions and extras are interpolated linearly, quaternions by slerp.

    Returns:
        ``s (M,)`` in [0, 1], positions ``(M, 3)``, quaternions ``(M, 4)``, extras ``(M, E)``.

    Raises:
        DemoError: bounds outside the recording or keeping fewer than two samples.
    """
    t0, t1 = bounds
    if not (t[0] <= t0 < t1 <= t[-1]):
        raise DemoError(
            f"{source}: trim bounds {t0:g}:{t1:g} must satisfy {t[0]:g} <= t0 < t1 <= {t[-1]:g}"
        )
    if np.count_nonzero((t >= t0) & (t <= t1)) < 2:
        raise DemoError(f"{source}: trim bounds {t0:g}:{t1:g} keep fewer than two samples")
    tq = np.linspace(t0, t1, samples)
    pos = np.column_stack([np.interp(tq, t, position[:, i]) for i in range(3)])
    ext = np.empty((samples, extras.shape[1]))
    for k in range(extras.shape[1]):
        ext[:, k] = np.interp(tq, t, extras[:, k])
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    a = ((tq - t[i]) / (t[i + 1] - t[i]))[:, None]
    rel = qlog(qmul(qconj(quaternion[i]), quaternion[i + 1]))
    quat = qmul(quaternion[i], qexp(a * rel))
    quat = sign_continuous(quat)
    if np.dot(quat[0], quaternion[i[0]]) < 0:
        quat = -quat
    s = (tq - t0) / (t1 - t0)
    return s, pos, quat, ext
