"""Where a pressing reference reaches and leaves its depth: a blend as long as the joints'
acceleration limits need.

While a spring tool presses, the ranked reference holds the contact plan's depth: the distance
``s`` from the path to the surface counts up to ``touch`` only (:meth:`ContactPlan.pressed`,
``min(s, touch)``). Where ``s`` crosses ``touch`` the path still approaches (or leaves) the
surface at ``ṡ``, so ``min`` steps the reference's velocity along the tool axis by ``|ṡ|``:
on the door runs a 5-8.5 m/s² spike of ~10 ms, many times the joint accelerations synthesis'
time scaling ranked the path with. Here ``min(s, touch)`` is rounded at every crossing ``t_c``
by convolving the kink with a smooth kernel of length ``T`` (the quintic smoothstep's
derivative, peak ``KERNEL_PEAK / T``): exact outside ``t_c ± T/2``, C1 through it, never
deeper than ``min`` and at most ``ROUNDING_DEPTH |ṡ| T`` shallower. Its acceleration along
the tool axis peaks at ``KERNEL_PEAK |ṡ| / T``; the joints need ``J⁺ z`` times that, so

    T = KERNEL_PEAK |ṡ| max_j (|(J⁺ z)_j| / (BLEND_FRACTION a_j))

(``J⁺``: pseudo-inverse of the tcp Jacobian at the ranked configuration of ``t_c``, ``z`` the
tool axis, ``a_j`` the acceleration limits the time scaling used) keeps the blend itself
within those limits; ``T`` is at least ``MIN_SAMPLES`` samples of the grid it is computed on.

The depth beyond synthesis' compression ``A = touch + depth − c`` ramps in over the approach
(``v``, a smoothstep of ``s`` over the ramp ``R``): its acceleration along the tool axis peaks
near ``RAMP_PEAK A ṡ² / (R − touch)²``, so the same limits ask for
``R ≥ touch + sqrt(RAMP_PEAK A ṡ² max_j (|(J⁺ z)_j| / (BLEND_FRACTION a_j)))``; the ramp is
that or ``PRESS_RAMP``, whichever is longer (:func:`pressed_on_grid`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.backends.contact import ContactPlan
from flexauto.control.model import ControlModel

__all__ = [
    "BLEND_FRACTION",
    "KERNEL_PEAK",
    "PRESS_RAMP",
    "RAMP_PEAK",
    "ROUNDING_DEPTH",
    "Crossings",
    "blend_times",
    "crossings",
    "leverage",
    "pressed_on_grid",
    "rounded_touch",
]

KERNEL_PEAK = 1.875  # peak of the kernel 30 x² (1 − x)² on [0, 1] (the quintic's slope)
ROUNDING_DEPTH = 0.078125  # the rounding's largest depth, per |ṡ| T: ∫₀^½ smoothstep
BLEND_FRACTION = 1.0  # of each joint's acceleration limit the blend alone may use
MIN_SAMPLES = 4  # a blend spans at least this many grid samples
RAMP_PEAK = 10.0 / np.sqrt(3.0)  # largest |smoothstep''| of the quintic on [0, 1]
PRESS_RAMP = 0.02  # [m] the shortest ramp of the depth (twice the contact window)
FAR = 0.1  # [m] a distance counted as no contact (a ray that misses, in re-timing)


class Crossings(NamedTuple):
    """Where a distance signal crosses ``touch`` (falling: the press begins; rising: it
    ends).

    Attributes:
        t: Crossing times [s].  # (C,)
        rate: ``|ṡ|`` there [m/s].  # (C,)
    """

    t: np.ndarray
    rate: np.ndarray


def crossings(t: npt.ArrayLike, s: npt.ArrayLike, touch: float) -> Crossings:
    """The times ``s (N,)`` [m] on the grid ``t (N,)`` [s] crosses ``touch`` [m] (linear
    between samples) and the rate ``|ṡ|`` there (the grid's central differences)."""
    t, s = np.asarray(t, dtype=float), np.asarray(s, dtype=float)
    u = s - touch
    k = np.flatnonzero((u[:-1] > 0) != (u[1:] > 0))  # (C,) the sample before each crossing
    tc = t[k] + u[k] / (u[k] - u[k + 1]) * (t[k + 1] - t[k])  # signs differ: no 0 / 0
    rate = np.abs(np.interp(tc, t, np.gradient(s, t))) if t.size > 1 else np.zeros(0)
    return Crossings(tc, rate)


def leverage(arm: ControlModel, q: npt.ArrayLike, fraction: float = BLEND_FRACTION) -> np.ndarray:
    """``max_j |(J⁺ z)_j| / (fraction a_j)`` [s²/m] at each configuration ``q (C, nq)``
    (model order): the joints' acceleration, over their limits, per m/s² along the tool
    axis (``J⁺`` of the tcp Jacobian, the tool unloaded as the reference's tcp).  # (C,)"""
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    model, data, fid, idx = arm.model, arm.model.createData(), arm.robot.tcp_frame, arm.arm
    limit = fraction * arm.arm_acceleration  # (n,) [rad/s²]
    out = np.empty(len(Q))
    for c, qc in enumerate(Q):
        qf = arm.full_q(qc[idx])
        J = pin.computeFrameJacobian(model, data, qf, fid, pin.LOCAL_WORLD_ALIGNED)
        J = J.reshape(6, -1)[:, idx]  # (6, nv): pinocchio gives (6,) when nv = 1
        z = pin.updateFramePlacement(model, data, fid).rotation[:, 2]
        per_axis = np.linalg.pinv(J) @ np.concatenate([z, np.zeros(3)])  # (n,) [rad/m]
        out[c] = float(np.max(np.abs(per_axis) / limit))
    return out


def blend_times(
    arm: ControlModel,
    q: npt.ArrayLike,
    rate: npt.ArrayLike,
    grid_dt: float,
    fraction: float = BLEND_FRACTION,
) -> np.ndarray:
    """The blend length ``T`` [s] at each crossing.

    Args:
        arm: The arm model (its acceleration limits and tcp Jacobian).
        q: Ranked configurations at the crossings (model order).  # (C, nq)
        rate: ``|ṡ|`` at the crossings [m/s].  # (C,)
        grid_dt: Sample spacing of the signal the blend is applied to [s].
        fraction: Of each joint's acceleration limit the blend may use.
    """
    rate = np.asarray(rate, dtype=float)
    lev = leverage(arm, q, fraction)[: rate.size] if rate.size else np.zeros(0)
    return _lengths(rate, lev, grid_dt)


def _lengths(rate: np.ndarray, lev: np.ndarray, grid_dt: float) -> np.ndarray:
    """``T = KERNEL_PEAK |ṡ| leverage``, at least ``MIN_SAMPLES`` grid samples [s].  # (C,)"""
    return np.maximum(KERNEL_PEAK * rate * lev, MIN_SAMPLES * grid_dt)


def pressed_on_grid(
    arm: ControlModel,
    plan: ContactPlan,
    t: npt.ArrayLike,
    distance: npt.ArrayLike,
    q: npt.ArrayLike,
    held: npt.ArrayLike,
) -> tuple[np.ndarray, np.ndarray]:
    """The depth a ranked pressing reference holds and its ramp weight, ``(d, v)`` [m], [-],
    on the run grid ``t (N,)`` [s] (:meth:`ContactPlan.pressed` with the kinks rounded and
    the ramp as long as the acceleration limits ask, module docstring).

    Args:
        arm: The arm model.
        plan: The contact plan.
        t: The run grid [s].  # (N,)
        distance: :meth:`ContactPlan.timing_distance` (with ``FAR``) re-timed onto it [m].  # (N,)
        q: The ranked joint path on it (model order).  # (N, nq)
        held: Synthesis' compression of the tool there [m].  # (N,)
    """
    t, s, Q = np.asarray(t, dtype=float), np.asarray(distance, dtype=float), np.asarray(q)
    cross = crossings(t, s, plan.touch)
    k = np.clip(np.searchsorted(t, cross.t), 0, t.size - 1)  # (C,) the sample after each
    lev = leverage(arm, Q[k]) if k.size else np.zeros(0)
    length = _lengths(cross.rate, lev, float(t[1] - t[0]))
    ramp = PRESS_RAMP
    if k.size:
        amplitude = np.abs(plan.touch + plan.depth - np.asarray(held, dtype=float)[k])  # (C,)
        fading = (s > plan.touch) & (s < 2 * PRESS_RAMP)
        speed = float(np.max(np.abs(np.gradient(s, t))[fading], initial=0.0))  # [m/s]
        need = plan.touch + np.sqrt(RAMP_PEAK * amplitude * speed**2 * lev)  # (C,) [m]
        ramp = float(np.clip(np.max(need), PRESS_RAMP, FAR))
    touching = rounded_touch(t, s, plan.touch, cross, length)
    return plan.pressed(ramp, s, touching)


def rounded_touch(
    t: npt.ArrayLike, s: npt.ArrayLike, touch: float, cross: Crossings, length: npt.ArrayLike
) -> np.ndarray:
    """``min(s, touch)`` [m] on the grid ``t (N,)`` [s] with the kink at each crossing rounded
    over its blend ``length (C,)`` [s] (the crossings of ``s`` itself: :func:`crossings`;
    the rounding of a crossing at rate ``ṡ`` subtracts ``|ṡ| T ψ((t − t_c) / T)``, which
    cancels the kink's velocity step exactly).  # (N,)"""
    t, s = np.asarray(t, dtype=float), np.asarray(s, dtype=float)
    out = np.minimum(s, touch)
    for tc, rate, T in zip(cross.t, cross.rate, np.asarray(length, dtype=float), strict=True):
        near = np.abs(t - tc) < 0.5 * T
        out[near] -= rate * T * _psi((t[near] - tc) / T)
    return out


def _psi(x: np.ndarray) -> np.ndarray:
    """The kernel-smoothed ramp minus the ramp, ``∫₋½ˣ (x − y) k(y) dy − max(x, 0)`` for the
    kernel ``k`` (the quintic smoothstep's slope on ``[−½, ½]``); even, 0 with its first two
    derivatives at ``±½`` and outside.  # (N,)"""
    y = np.abs(np.asarray(x, dtype=float))
    z = np.minimum(y + 0.5, 1.0)
    return np.where(y < 0.5, z**4 * (2.5 - 3.0 * z + z * z) - y, 0.0)
