"""The start-up motion: joint-space point-to-point moves from rest to the first pose.

A quintic (minimum-jerk) blend ``q(s) = q_0 + (q_1 − q_0)(10 s³ − 15 s⁴ + 6 s⁵)``, ``s = t/T``,
starts and ends at rest with zero acceleration. Its peak velocity is ``1.875 |Δ| / T`` and
its peak acceleration ``5.7735 |Δ| / T²``, so ``T`` follows from each joint's limits.

The straight joint-space move from rest can sweep the tool through the scene (a PowerBall arm
folding down onto the door). :func:`collision_free_via` finds intermediate waypoints, tried in
a fixed order: none (the direct move); the first pose backed off along the tool axis
(``APPROACH_DISTANCES``; the last segment is then a short approach); the joints moved in
stages (proximal joints first, then distal first); both. Every segment is checked with the one
collision rule set every ``resolution`` of joint motion. :class:`StartupMove` runs the
segments one after the other, each from rest to rest within the limits. Synthesis' collision
stage and the run's start-up planner call the same function, so a start-up synthesis passes
is the one the run executes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import numpy.typing as npt

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.ik import PoseIK
from flexauto.errors import ControlError
from flexauto.geometry import SE3

__all__ = [
    "APPROACH_DISTANCES", "START_RESOLUTION", "PointToPoint", "StartupMove", "collision_free_via",
    "dense_path", "first_collision",
]  # fmt: skip

APPROACH_DISTANCES = (0.05, 0.1, 0.2, 0.3)  # [m]: first pose backed off along the tool axis
START_RESOLUTION = 0.02  # [rad]: largest joint step between two collision checks
Verdict = Callable[[np.ndarray], str]  # full-model q (nq,) -> "" (free) or the collision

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

    def __post_init__(self) -> None:
        # q0 and q1 - q0 as floats, for floats() (the same IEEE subtraction per element)
        object.__setattr__(self, "_floats", (self.q0.tolist(), (self.q1 - self.q0).tolist()))

    def _blend(self, t: float) -> tuple[float, float, float]:
        """The blend ``h(s)`` and its time derivatives ``ḣ``, ``ḧ`` at ``t`` [s]."""
        T = self.duration
        s = min(max(t / T, 0.0), 1.0)
        h = s**3 * (10 - 15 * s + 6 * s * s)
        hd = 30 * s * s * (1 - s) ** 2 / T
        hdd = 60 * s * (1 - s) * (1 - 2 * s) / T**2
        return h, hd, hdd

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, q̇, q̈)`` at time ``t`` [s] (held at the goal after ``T``).  # each (n,)"""
        h, hd, hdd = self._blend(t)
        d = self.q1 - self.q0
        return self.q0 + h * d, hd * d, hdd * d

    def blend_at(self, t: float) -> tuple[float, float, float, list[float], list[float]]:
        """:meth:`__call__`'s factors at ``t`` [s] as floats: ``(h, ḣ, ḧ, q0, Δ)`` with
        ``q = q0 + h Δ``, ``q̇ = ḣ Δ``, ``q̈ = ḧ Δ`` per joint (``q0``, ``Δ = q1 - q0`` as
        lists). numpy's elementwise ``+``, ``-``, ``*`` of float64 are the IEEE operations
        of Python's floats, so these products are :meth:`__call__`'s values bit for bit
        (the fused start-up tick computes them in its joint loop: no arrays to build)."""
        h, hd, hdd = self._blend(t)
        q0, d = self._floats  # type: ignore[attr-defined]
        return h, hd, hdd, q0, d

    def __repr__(self) -> str:
        return f"PointToPoint(joints={self.q0.size}, duration={self.duration:.3f} s)"


@dataclass(frozen=True, eq=False)
class StartupMove:
    """Quintic moves through waypoints, one after the other, each from rest to rest.

    Attributes:
        segments: The moves, each ending where the next starts.
    """

    segments: tuple[PointToPoint, ...]

    @classmethod
    def within_limits(
        cls,
        waypoints: Sequence[npt.ArrayLike],
        velocity: npt.ArrayLike,
        acceleration: npt.ArrayLike,
        scale: float = 0.5,
        min_duration: float = 0.5,
    ) -> StartupMove:
        """Each segment between neighbouring ``waypoints`` [rad] as
        :meth:`PointToPoint.within_limits` times it.  # each (n,), at least two

        Raises:
            ControlError: Fewer than two waypoints.
        """
        if len(waypoints) < 2:
            raise ControlError(
                f"a start-up move needs a start and a goal (2 waypoints or more), got "
                f"{len(waypoints)}"
            )
        return cls(tuple(
            PointToPoint.within_limits(a, b, velocity, acceleration, scale, min_duration)
            for a, b in pairwise(waypoints)
        ))  # fmt: skip

    @property
    def q0(self) -> np.ndarray:
        """Start [rad].  # (n,)"""
        return self.segments[0].q0

    @property
    def q1(self) -> np.ndarray:
        """Goal [rad].  # (n,)"""
        return self.segments[-1].q1

    def __post_init__(self) -> None:
        object.__setattr__(self, "_duration", float(sum(s.duration for s in self.segments)))

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return self._duration  # type: ignore[attr-defined]

    def _segment(self, t: float) -> tuple[PointToPoint, float]:
        """The segment running at ``t`` [s] and the time into it [s]."""
        for seg in self.segments[:-1]:
            if t < seg.duration:
                return seg, t
            t -= seg.duration
        return self.segments[-1], t

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, q̇, q̈)`` at time ``t`` [s] (held at the goal after the end).  # each (n,)"""
        seg, t = self._segment(t)
        return seg(t)

    def blend_at(self, t: float) -> tuple[float, float, float, list[float], list[float]]:
        """The running segment's :meth:`PointToPoint.blend_at` at ``t`` [s]."""
        seg, t = self._segment(t)
        return seg.blend_at(t)

    def __repr__(self) -> str:
        return (
            f"StartupMove(joints={self.q0.size}, segments={len(self.segments)}, "
            f"duration={self.duration:.3f} s)"
        )


def first_collision(
    arm: ArmModel, waypoints: Sequence[np.ndarray], verdict: Verdict,
    resolution: float = START_RESOLUTION,
) -> str:  # fmt: skip
    """The first collision on the straight joint-space segments through arm ``waypoints``
    [rad] (checked every ``resolution`` [rad] of the largest joint motion), or ``""``."""
    for q in dense_path(np.asarray(waypoints, dtype=float), resolution)[0]:
        why = verdict(arm.full_q(q))
        if why:
            return why
    return ""


def dense_path(q_path: np.ndarray, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """The waypoints and interpolated configurations between them.

    Returns:
        Configurations ``(M, nq)`` and, for each, the index of the waypoint it ends at.
    """
    out, seg = [q_path[:1]], [np.zeros(1, dtype=int)]
    for k, (a, b) in enumerate(pairwise(q_path)):
        n = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + s * (b - a))
        seg.append(np.full(n, k + 1))
    return np.concatenate(out), np.concatenate(seg)


def collision_free_via(
    arm: ArmModel, q_rest: npt.ArrayLike, q_start: npt.ArrayLike, verdict: Verdict,
    resolution: float = START_RESOLUTION,
) -> tuple[tuple[np.ndarray, ...] | None, str]:  # fmt: skip
    """Intermediate waypoints of a collision-free start-up move (see the module doc).

    Args:
        arm: The arm model (its tool unloaded, as at start-up).
        q_rest: Arm rest configuration [rad].  # (n,)
        q_start: Arm configuration at the first pose [rad].  # (n,)
        verdict: The collision rule set on a full-model configuration.
        resolution: Largest joint step between two checks [rad].

    Returns:
        ``(via, why)``: ``via`` the waypoints between rest and start (``()``: the direct move
        is free), or None when no tried move is free; ``why`` the direct move's first
        collision (``""`` when it is free).  # via: each (n,)
    """
    rest = np.asarray(q_rest, dtype=float)
    start = np.asarray(q_start, dtype=float)
    direct = first_collision(arm, [rest, start], verdict, resolution)
    if not direct:
        return (), ""
    for via in _candidate_vias(arm, rest, start):
        if not first_collision(arm, [rest, *via, start], verdict, resolution):
            return via, direct
    return None, direct


def _candidate_vias(
    arm: ArmModel, rest: np.ndarray, start: np.ndarray
) -> Iterator[tuple[np.ndarray, ...]]:
    """The waypoint sets tried, in order (built lazily: the direct move is usually free)."""
    pose, ik = arm.tcp_pose(start), PoseIK(arm)
    approaches = []
    for d in APPROACH_DISTANCES:  # the first pose backed off along the tool axis
        back = SE3(pose.rotation, pose.translation - d * pose.rotation[:, 2])
        res = ik.solve(back, start, arm.q_open)
        if res.success:
            approaches.append(res.q)
            yield (res.q,)
    for goal, tail in ((start, ()), *((a, (a,)) for a in approaches)):
        for w in _staged(rest, goal):
            yield (w, *tail)


def _staged(rest: np.ndarray, goal: np.ndarray) -> Iterator[np.ndarray]:
    """Waypoints that move some joints first: the proximal ones, then the distal ones."""
    n = rest.size
    for k in range(1, n):
        yield np.concatenate([goal[:k], rest[k:]])
    for k in range(1, n):
        yield np.concatenate([rest[:k], goal[k:]])
