"""Pressing into a surface with a spring-loaded tool: the reference offset.

The learned path lies on the surface (the pen tip touching it). To press with the task's
force the tool must go deeper by the spring's compression beyond its preload:
``depth = (F − k (q_ref − q_upper)) / k`` (the pen: ``(20 − 10) / 1000 = 10 mm``). Along the
path, the signed distance ``s`` from each reference tcp to the scene surface along the tool
axis (MuJoCo ray cast, robot geoms excluded) sets the offset ``o = w(s) (s + depth)``, where
the contact weight ``w`` is 1 in contact (``s ≤ touch``, 1 mm) and falls smoothly to 0
at ``s = window``; the offset reference is ``p + o z_tool``. ``w`` is logged as the ``contact``
signal and weights the wrench feed-forward.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.assembly.arm import press_depth as arm_press_depth
from flexauto.assembly.assembly import Assembly
from flexauto.errors import BackendError, ControlError
from flexauto.geometry import quat_to_matrix

__all__ = ["ContactPlan", "plan_contact", "press_depth"]

_SCENE_GROUPS = np.array([1, 1, 0, 0, 1, 1], dtype=np.uint8)  # robot geoms: groups 2, 3


def press_depth(assembly: Assembly, force: float) -> float:
    """Compression beyond first touch [m] for which the tool's spring pushes ``force`` [N]
    (the arm model's spring law, :func:`flexauto.assembly.arm.press_depth`).

    Returns 0 when the tool has no passive spring joint (a rigid tool: no offset).

    Raises:
        BackendError: The force is outside what the spring can give over its travel.
    """
    try:
        return arm_press_depth(assembly, force)
    except ControlError as exc:
        raise BackendError(str(exc)) from None


class ContactPlan(NamedTuple):
    """Offset of the reference into the surface.

    Attributes:
        distance: Signed distance from the reference tcp to the surface along z [m].  # (T,)
        weight: Contact weight ``w`` in [0, 1].  # (T,)
        offset: Offset along the tool axis [m].  # (T,)
        position: Offset reference positions [m].  # (T, 3)
        depth: Compression beyond first touch [m].
        touch: Distances up to this count as touching (``w = 1``) [m].
    """

    distance: np.ndarray
    weight: np.ndarray
    offset: np.ndarray
    position: np.ndarray
    depth: float
    touch: float = 1e-3

    def pressed(
        self,
        ramp: float = 0.02,
        distance: npt.ArrayLike | None = None,
        touching: npt.ArrayLike | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The depth a pressing reference holds and its weight: ``(v (min(s, touch) + depth),
        v)`` [m], [-], each (T,) (or like ``distance``).

        ``v`` rises like the contact weight (smoothstep) but over ``ramp`` [m] instead of the
        contact window (the default, twice the window, halves the acceleration of an
        approach that reaches for the depth at speed); where the tool is fully in contact
        ``v = w = 1`` and the depth is :attr:`offset`.

        Args:
            ramp: Distance over which ``v`` fades in [m].
            distance: The signed distances ``s`` to evaluate (default :attr:`distance`; e.g.
                :meth:`timing_distance` re-timed onto a run's grid) [m].
            touching: What counts of the distance instead of ``min(s, touch)`` (like
                ``distance``; the run rounds the kink where ``s`` crosses ``touch``:
                :mod:`flexauto.control.press_blend`) [m].
        """
        d = self.distance if distance is None else np.asarray(distance, dtype=float)
        hit = np.isfinite(d)
        s = np.where(hit, d, 0.0)
        v = np.where(hit, 1.0 - _smoothstep((s - self.touch) / (ramp - self.touch)), 0.0)
        held = np.minimum(s, self.touch) if touching is None else np.asarray(touching, dtype=float)
        return np.where(v > 0, v * (held + self.depth), 0.0), v

    def timing_distance(self, far: float = 0.02) -> np.ndarray:
        """:attr:`distance` at most ``far`` [m], a miss counted as ``far``: the same
        :meth:`pressed` depths for any ramp up to ``far`` (0 from the ramp on), finite, to
        re-time by interpolation.  # (T,)"""
        return np.minimum(np.where(np.isfinite(self.distance), self.distance, far), far)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x * x)


def plan_contact(
    model: mujoco.MjModel,
    position: npt.ArrayLike,
    quaternion: npt.ArrayLike,
    depth: float,
    window: float = 0.01,
    back: float = 0.05,
    touch: float = 1e-3,
) -> ContactPlan:
    """Ray-cast the tool axis of every reference pose and offset the pressing part.

    Args:
        model: The compiled world.
        position: Reference tcp positions [m].  # (T, 3)
        quaternion: Reference orientations (w, x, y, z).  # (T, 4)
        depth: Compression beyond first touch [m] (:func:`press_depth`).
        window: Distance over which the contact weight fades in [m].
        back: The ray starts this far behind the tcp [m] (catches a path slightly inside).
        touch: Distances up to this count as touching, ``w = 1`` [m] (a learned path and a
            faceted mesh differ by a fraction of a millimetre).
    """
    P = np.asarray(position, dtype=float)
    Q = np.asarray(quaternion, dtype=float)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    geomid = np.zeros(1, dtype=np.int32)
    dist = np.full(len(P), np.inf)
    axes = np.empty_like(P)
    for k, (p, q) in enumerate(zip(P, Q, strict=True)):
        R = quat_to_matrix(q)
        z = R[:, 2]
        axes[k] = z
        # three rays 0.1 mm apart: a ray through a mesh edge can slip past the front face
        for shift in (0.0, 1e-4, -1e-4):
            start = p - back * z + shift * (R[:, 0] + R[:, 1])
            hit = mujoco.mj_ray(model, data, start, z, _SCENE_GROUPS, 1, -1, geomid)
            if hit >= 0:
                dist[k] = min(dist[k], hit - back)
    fade = (dist - touch) / (window - touch)
    weight = np.where(np.isfinite(dist), 1.0 - _smoothstep(fade), 0.0)
    offset = np.where(weight > 0, weight * (np.where(np.isfinite(dist), dist, 0.0) + depth), 0.0)
    return ContactPlan(dist, weight, offset, P + offset[:, None] * axes, depth, touch)
