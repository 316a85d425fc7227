"""A seeded synthetic demonstrator: ground-truth motion plus human-like variation.

The variation model follows what a person with a tracked demonstrator tool produces: a
different speed profile every time (+-20 %), smooth path deviations (about 2 mm and 2 deg RMS),
hand tremor (about 0.5 mm at 8-12 Hz), idle data before and after the motion, sampled at 100 Hz
like the paper's motion capture, with quaternions in the tracker's ``w >= 0`` convention (so
they jump sign, as real recordings do).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flexauto.geometry import qexp, qmul

__all__ = ["GroundTruth", "HumanVariation", "demonstrate"]

# A ground-truth motion: phase s (M,) in [0, 1] -> dict with "position" (M, 3), "quaternion"
# (M, 4), optionally "normal" (M, 3) (unit contact normal, zero when free: deviations and
# tremor along it are removed, the tool stays on the surface) and extra columns (M,).
GroundTruth = Callable[[np.ndarray], dict[str, np.ndarray]]


@dataclass(frozen=True)
class HumanVariation:
    """Parameters of the human variation.

    Attributes:
        speed: Largest relative change of the local speed and of the total duration.
        path_std: RMS of the smooth position deviation [m].
        angle_std: RMS of the smooth orientation deviation [rad].
        tremor: Tremor amplitude per axis [m].
        tremor_band: Tremor frequency band [Hz].
        idle: Range of the idle time before and after the motion [s].
        rate: Sampling rate [Hz].
    """

    speed: float = 0.2
    path_std: float = 0.002
    angle_std: float = float(np.deg2rad(2.0))
    tremor: float = 0.0005
    tremor_band: tuple[float, float] = (8.0, 12.0)
    idle: tuple[float, float] = (0.5, 1.5)
    rate: float = 100.0


def _smooth_noise(rng: np.random.Generator, s: np.ndarray, rms: float, modes: int = 4):
    """Three smooth random functions of the phase with the given total RMS.  # (M, 3)"""
    k = np.arange(1, modes + 1)
    c = rng.normal(size=(3, modes)) / k
    phi = rng.uniform(0, 2 * np.pi, size=(3, modes))
    f = np.einsum("mak,ak->ma", np.sin(np.pi * k * s[:, None, None] + phi[None]), c)
    f -= f.mean(axis=0)
    return f * (rms / np.sqrt(np.mean(np.sum(f * f, axis=1))))


def demonstrate(
    motion: GroundTruth,
    duration: float,
    rng: np.random.Generator,
    variation: HumanVariation | None = None,
) -> dict[str, np.ndarray]:
    """One synthetic demonstration of ``motion``.

    Args:
        motion: The ground truth, a function of the phase.
        duration: Nominal duration of the motion [s] (idle time excluded).
        rng: Random generator (seed it for reproducible data).
        variation: Variation parameters.

    Returns:
        Columns ``t, x, y, z, qw, qx, qy, qz`` and the motion's extra columns.  # each (N,)
    """
    v = variation or HumanVariation()
    D = duration * (1.0 + rng.uniform(-v.speed, v.speed))
    a, b = rng.uniform(-1, 1, size=2)
    a, b = v.speed * a / (abs(a) + abs(b)) * 0.999, v.speed * b / (abs(a) + abs(b)) * 0.999
    i0, i1 = rng.uniform(*v.idle, size=2)
    n = round((i0 + D + i1) * v.rate) + 1
    t_rel = np.arange(n) / v.rate
    tau = np.clip((t_rel - i0) / D, 0.0, 1.0)
    # ds/dtau = 1 + a cos(2 pi tau) + b cos(4 pi tau), within 1 +- speed
    s = tau + a * np.sin(2 * np.pi * tau) / (2 * np.pi) + b * np.sin(4 * np.pi * tau) / (4 * np.pi)
    gt = motion(np.clip(s, 0.0, 1.0))
    dev = _smooth_noise(rng, s, v.path_std)
    f = rng.uniform(*v.tremor_band, size=3)
    ph = rng.uniform(0, 2 * np.pi, size=3)
    dev = dev + v.tremor * np.sin(2 * np.pi * f[None, :] * t_rel[:, None] + ph[None, :])
    normal = gt.get("normal")
    if normal is not None:
        dev = dev - np.sum(dev * normal, axis=1, keepdims=True) * normal
    pos = gt["position"] + dev
    rot = _smooth_noise(rng, s, v.angle_std)
    q = qmul(gt["quaternion"], qexp(0.5 * rot))
    q = np.where(q[:, :1] < 0.0, -q, q)  # tracker convention: w >= 0
    t = round(float(rng.uniform(0.0, 100.0)), 2) + t_rel
    cols = {"t": t, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}
    cols.update({"qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})
    for key, val in gt.items():
        if key not in ("position", "quaternion", "normal"):
            cols[key] = val
    return cols
