"""The chain of joint centres: lengths that no joint motion changes (the wrist-reach cut).

A serial arm of revolute joints is a chain of rigid bodies. Pick on every joint axis the
points nearest to the neighbouring axes (where two axes intersect, as the two axes of a
PowerBall module do, both are the intersection: the module's *centre*). Walking from the base
to the tool, these points ``P_0, P_1, ..., P_m`` have three invariants under every joint
motion (proof in :mod:`flexauto.synthesis.search`):

* ``P_0`` (on the first axis) is fixed in the world: nothing before the first joint moves;
* ``d_i = |P_i - P_{i-1}|`` is constant: both points are fixed in the same rigid body (the
  child of one joint and the parent of the next; or both on one axis, which the joint keeps);
* ``P_m`` (on the last axis) is fixed in the tcp frame, ``P_m = T · w``: nothing after the
  last joint moves, except the tool's own held joints (a prismatic slide moves ``w`` by at
  most half its travel about the mid value used here).

This module computes those invariants from module data: :class:`ModuleGeometry` per module
(its joint axes' centres in its connector frames, at q = 0) and :class:`CentreChain` per
assembly (the lengths between centres, the first centre in the world, the last in the tcp
frame, and the angle ranges at two-axis modules: the wrist's cone and the elbows). For a task,
:mod:`flexauto.synthesis.wrist` turns them into the wrist-reach cut.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Literal

import numpy as np

from flexauto.assembly.assembly import mating, module_tree
from flexauto.geometry import SE3
from flexauto.modules.data import Joint, ModuleData

__all__ = ["CentreChain", "ModuleGeometry", "chain_to", "joint_motion"]

PieceKind = Literal["rigid", "joint", "tool", "unsupported"]


def _closest(p: np.ndarray, u: np.ndarray, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
    """Points of the lines ``p + s u`` and ``q + t v`` (unit ``u``, ``v``) nearest to each
    other (for parallel lines: ``p`` and its foot on the other line)."""
    w = p - q
    b = float(u @ v)
    den = 1.0 - b * b
    if den < 1e-12:
        return p, q + float(w @ v) * v
    d, e = float(u @ w), float(v @ w)
    s = (b * e - d) / den
    t = (e - b * d) / den
    return p + s * u, q + t * v


def chain_to(module: ModuleData, body: str) -> list[Joint]:
    """The joints from the module's root to ``body``, root first."""
    parent_joint = {j.child: j for j in module.joints}
    chain: list[Joint] = []
    name = body
    while name in parent_joint:
        chain.append(parent_joint[name])
        name = parent_joint[name].parent
    chain.reverse()
    return chain


def joint_motion(joint: Joint, move: float) -> SE3:
    """The joint's motion at value ``move`` ([rad] about, or [m] along, its z axis)."""
    if joint.kind == "revolute":
        rot = np.array([[np.cos(move), -np.sin(move), 0], [np.sin(move), np.cos(move), 0],
                        [0, 0, 1.0]])  # fmt: skip
        return SE3.from_rotation(rot)
    return SE3.from_translation([0.0, 0.0, move])


@dataclass(frozen=True, eq=False)
class ModuleGeometry:
    """One module's share of the chain of centres, in its connector frames (at q = 0).

    Attributes:
        kind: ``rigid`` (no joint moves its exit), ``joint`` (revolute arm joints on the way to
            the exit), ``tool`` (an end-effector: the tcp, held tool joints) or ``unsupported``
            (a prismatic arm joint or a revolute held joint: no invariant is claimed).
        through: Exit frame in the entry frame (the distal connector, or the tcp of a tool;
            for a joint module at q = 0). The entry frame is the frame of the connector the
            module is mounted on (the base frame for a base).
        entry_point: First centre in the entry frame [m] (joint modules).  # (3,)
        inner: Lengths between the module's consecutive centres [m] (0 where axes meet).
        exit_point: Last centre in the exit frame [m] (joint modules).  # (3,)
        slack: Largest move of the tcp by held tool joints about ``through`` [m] (tools).
        wrist: For a module of exactly two revolute axes that meet (a spherical wrist of two
            axes, like a PowerBall): the first axis in the entry frame, the second in the exit
            frame (unit vectors) and the angle between them [rad]; else None.
    """

    kind: PieceKind
    through: SE3
    entry_point: np.ndarray
    inner: tuple[float, ...]
    exit_point: np.ndarray
    slack: float
    wrist: tuple[np.ndarray, np.ndarray, float] | None = None

    @classmethod
    def of(cls, module: ModuleData) -> ModuleGeometry:
        """The geometry of ``module`` (its tool joints held at mid travel)."""
        exit_conn = module.connector("distal")
        tool = module.kind == "eef"
        if exit_conn is not None and not tool:
            exit_body, exit_pose = exit_conn.body, exit_conn.pose
        elif module.tcp is not None:
            exit_body, exit_pose = module.tcp
        else:  # ends nothing (no distal connector, no tcp): never inside a chain
            return cls("unsupported", SE3.identity(), np.zeros(3), (), np.zeros(3), 0.0)
        chain = chain_to(module, exit_body)
        mid = {j.name: 0.5 * (j.lower + j.upper) if tool or j.passive else 0.0 for j in chain}
        frame: dict[str, SE3] = {module.root.name: mating(module)}  # body frames, entry axes
        axes: list[tuple[np.ndarray, np.ndarray]] = []
        slack, kind = 0.0, "tool" if tool else "rigid"
        for body, joint in module_tree(module):
            if joint is None:
                continue
            jf = frame[joint.parent] @ joint.pose_parent
            held = tool or joint.passive
            on_chain = joint in chain
            motion = joint_motion(joint, mid.get(joint.name, 0.0))
            frame[body.name] = jf @ motion @ joint.pose_child
            if not on_chain:
                continue
            if joint.kind == "prismatic" and held:
                slack += 0.5 * (joint.upper - joint.lower)
            elif joint.kind == "prismatic" or held:
                kind = "unsupported"
            else:
                axes.append((jf.translation, jf.rotation[:, 2]))
                kind = "joint" if kind != "unsupported" else kind
        through = frame[exit_body] @ exit_pose
        if kind != "joint":
            return cls(kind, through, np.zeros(3), (), np.zeros(3), slack)  # type: ignore[arg-type]
        # Two points per axis: nearest the previous axis (in) and the next one (out); a
        # single axis, or the first / last one, uses one point for both.
        near = [_closest(p, u, q, v) for (p, u), (q, v) in pairwise(axes)]
        ins = [near[0][0] if near else axes[0][0]] + [b for _, b in near]
        outs = [a for a, _ in near] + [ins[-1]]
        points = [x for pair in zip(ins, outs, strict=True) for x in pair]
        inner = tuple(float(np.linalg.norm(b - a)) for a, b in pairwise(points))
        exit_point = through.inverse().apply(points[-1])
        wrist = None
        if len(axes) == 2 and max(inner) < 1e-12:
            u, v = axes[0][1], axes[1][1]
            beta = float(np.arccos(np.clip(u @ v, -1.0, 1.0)))
            wrist = (u, through.rotation.T @ v, beta)
        return cls("joint", through, points[0], inner, exit_point, 0.0, wrist)

    def __repr__(self) -> str:
        return f"ModuleGeometry({self.kind}, inner={np.round(self.inner, 4).tolist()})"


@dataclass(frozen=True)
class CentreChain:
    """The invariants of one assembly's chain of centres.

    Attributes:
        supported: Whether the invariants hold (False: a module claims none).
        first: First centre in the world [m] (the base pose applied).  # (3,)
        lengths: Distances between consecutive centres [m].
        wrist: Last centre in the tcp frame, ``w`` [m].  # (3,)
        slack: How far held tool joints can move ``w`` [m].
        zone: When the last joint module is a two-axis wrist after another joint module:
            ``(index, lo, hi, axis)``: ``lengths[index]`` is the segment into the wrist, the
            angle between it (wrist to previous centre) and the wrist's second axis lies in
            ``[lo, hi]`` [rad] at every configuration, and ``axis`` is that second axis in
            the tcp frame.  # axis: (3,)
        elbows: For each two-axis joint module between two others: ``(before, after, lo,
            hi)``: the angle at its centre between the segments ``lengths[before]`` (to the
            previous centre) and ``lengths[after]`` (to the next) lies in ``[lo, hi]`` [rad].
    """

    supported: bool
    first: np.ndarray
    lengths: tuple[float, ...]
    wrist: np.ndarray
    slack: float
    zone: tuple[int, float, float, np.ndarray] | None = None
    elbows: tuple[tuple[int, int, float, float], ...] = ()

    @classmethod
    def of(cls, pieces: Sequence[ModuleGeometry], base_pose: SE3) -> CentreChain:
        """The chain of an assembly from its modules' geometry, base first, tool last."""
        none = cls(False, np.zeros(3), (), np.zeros(3), 0.0)
        frame = base_pose  # the entry frame of the next module, in the world
        first: np.ndarray | None = None
        lengths: list[float] = []
        last = np.zeros(3)  # the last centre, in the current frame
        slack = 0.0
        zone: tuple[int, float, float, np.ndarray] | None = None
        elbows: list[tuple[int, int, float, float]] = []
        # the previous joint module, the angle (and index) of its segment in, and the
        # current frame's axes in its exit frame
        before: tuple[ModuleGeometry, float, int] | None = None
        turn = np.eye(3)
        for piece in pieces:
            if piece.kind == "unsupported":
                return none
            if piece.kind == "joint":
                zone = None
                alpha = np.nan
                if first is None:
                    first = frame.apply(piece.entry_point)
                else:
                    into = last - piece.entry_point
                    lengths.append(float(np.linalg.norm(into)))
                    zone = _zone(piece, into, len(lengths) - 1)
                    if before is not None:
                        elbow = _elbow(before, turn @ -into, len(lengths) - 1)
                        elbows += [elbow] if elbow is not None else []
                    alpha = _angle(into, piece.wrist[0]) if piece.wrist is not None else np.nan
                before = (piece, alpha, len(lengths) - 1)
                turn = np.eye(3)
                lengths += piece.inner
                frame, last = SE3.identity(), piece.exit_point
                continue
            slack += piece.slack
            frame = frame @ piece.through
            last = piece.through.inverse().apply(last)
            turn = turn @ piece.through.rotation
            if zone is not None:
                zone = (*zone[:3], piece.through.rotation.T @ zone[3])
        if first is None:
            return none
        return cls(True, first, tuple(lengths), last, slack, zone, tuple(elbows))


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    """The angle between two vectors [rad] (nan for a zero vector)."""
    n = float(np.linalg.norm(u) * np.linalg.norm(v))
    return float(np.arccos(np.clip(u @ v / n, -1.0, 1.0))) if n > 1e-12 else np.nan


def _band(alpha: float, beta: float) -> tuple[float, float]:
    """Angles a vector at ``alpha`` from one axis makes with a second axis at ``beta`` from
    the first, as it turns about the first: ``[|alpha - beta|, min(alpha + beta, 2 pi -
    alpha - beta)]`` (the spherical triangle inequality, every value attained)."""
    return abs(alpha - beta), min(alpha + beta, 2 * np.pi - alpha - beta)


def _elbow(
    before: tuple[ModuleGeometry, float, int], out: np.ndarray, after: int
) -> tuple[int, int, float, float] | None:
    """The angle range at a two-axis joint module's centre between the segment in (``alpha``
    from its first axis, fixed in its input body) and the segment out (``out``, fixed in its
    output body at ``gamma`` from the second axis). Turning about the first axis puts the
    segment in at an angle ``psi`` in ``_band(alpha, beta)`` from the second axis; turning
    about the second puts the segment out anywhere on its cone of half angle ``gamma``
    about it: the angle between the two is ``|psi - gamma|`` to ``min(psi + gamma, 2 pi -
    psi - gamma)``; the union over ``psi`` is one interval."""
    piece, alpha, into = before
    if piece.wrist is None or np.isnan(alpha):
        return None
    gamma = _angle(out, piece.wrist[1])
    if np.isnan(gamma):
        return None
    lo, hi = _band(alpha, piece.wrist[2])
    near = max(0.0, lo - gamma, gamma - hi)
    far = np.pi if lo <= np.pi - gamma <= hi else max(min(p + gamma, 2 * np.pi - p - gamma)
                                                      for p in (lo, hi))  # fmt: skip
    return into, after, near, float(far)


def _zone(
    piece: ModuleGeometry, into: np.ndarray, index: int
) -> tuple[int, float, float, np.ndarray] | None:
    """The wrist's cone: the vector to the previous centre makes the fixed angle ``alpha``
    with the first axis (both fixed in the input body); turning about the first axis keeps
    that angle, so against the second axis (at ``beta`` from the first) the angle lies in
    ``[|alpha - beta|, min(alpha + beta, 2 pi - alpha - beta)]``; the second joint turns about
    the second axis and keeps it."""
    if piece.wrist is None:
        return None
    d = float(np.linalg.norm(into))
    if d < 1e-9:
        return None
    a1, a2, beta = piece.wrist
    alpha = float(np.arccos(np.clip(into @ a1 / d, -1.0, 1.0)))
    return index, abs(alpha - beta), min(alpha + beta, 2 * np.pi - alpha - beta), a2
