"""The bodies the tcp carries, at the task's waypoints: the ``tcp collision`` cut of the search.

Everything after an arm's last joint (the distal body of the last joint module, the links
after it, the flange and the tool) is rigid with the tcp: its world pose at a waypoint is the
tcp pose times a fixed transform. So is the *core ball* of a sphere on the body the last joint
turns against (a PowerBall's middle body): the ball about the foot of the sphere's centre on
that joint's axis, as large as stays inside the sphere at every turn. The kinematic stage
reaches each waypoint's tcp pose within ``POSITION_TOL`` and ``ROTATION_TOL`` (with a free
tool axis: at any turn about the tool axis), and the collision stage checks the
configuration at every waypoint under :class:`~flexauto.backends.collision.CollisionRules`.
So when, at some waypoint, this *tcp group* penetrates a scene collision body, or the *world
group* (the base and what precedes the first joint: fixed), deeper than the rules allow at
every pose the kinematic stage could return, no configuration passes, whatever branch the IK
takes (proof in
:mod:`flexauto.synthesis.search`).

:class:`TcpGroup` holds a :class:`~flexauto.synthesis.rest.RestScene` of its own (the scene and
every module copy, the same geoms as the assembled model) and, per distinct (world group,
tcp group) pair of an assembly, the tcp group's geoms in the tcp frame (both built by
:class:`~flexauto.synthesis.tcp_shape.TcpShapes`); the verdict is
memoised on that pair, so many candidates share one check. MuJoCo's narrow phase
(``mj_geomDistance``) measures each pair. Which pairs count, and how deep, follows the rules:

* tcp group against scene: every collision body's geoms; the tool's tip (the tcp's body) may
  press as deep as its spring slide can still travel at the held value (``q - lower``);
* tcp group against world group: not within one module, not between neighbours (the
  assembler's exclusions); never one rigid group (joints lie between them);
* MuJoCo's ``contype`` / ``conaffinity`` filter; deeper than the tolerance plus
  ``TCP_MARGIN`` plus how far a point of the geom can move within the IK's tolerances.

With a free tool axis the circle of turns is covered by intervals: a pair at depth ``h`` at
turn ``theta`` stays deeper than its limit for turns within ``(h - limit) / rho`` of it
(``rho``: the geom's farthest point from the tool axis; penetration depth changes by at most
the largest displacement of a point). Tool joints sit where the kinematic stage holds them
(a spring tool compressed by the task's press force); fingers, and bodies a held tool joint
off the tcp chain moves, are left out (a cut only has to be sure). An assembly with a held
joint outside the tool, or an actuated tool joint on the tcp chain, claims nothing.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.modules.data import ModuleData
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.tcp_shape import TCP_MARGIN, GroupShape, TcpShapes
from flexauto.synthesis.wrist import WristPoses

__all__ = ["TCP_MARGIN", "GroupShape", "TcpGroup"]

MAX_TURNS = 512  # coverage intervals tried per waypoint before giving up (no cut)
MIN_TURN = 1e-4  # [rad]: an interval narrower than this ends the attempt (no cut)
PROBES = tuple(np.pi * k / 4 for k in (4, 2, 6, 1, 3, 5, 7))  # [rad]: tried before covering
MEMO = 1 << 16  # verdicts kept (distinct world group and tcp group pairs)


def _moved(why: str, old: int, new: int) -> str:
    """A verdict of an assembly whose last joint module is at position ``old``, for one with
    the same groups whose last joint module is at ``new``: the tcp group's bodies renamed."""

    def rename(mo: re.Match[str]) -> str:
        k = int(mo[1])
        return f"m{k + new - old}_" if k >= old else mo[0]

    return why if old == new else re.sub(r"\bm(\d+)_", rename, why)


def _rotation_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class TcpGroup:
    """The tcp-collision test of assemblies of one module set for one task.

    Args:
        modules: The set's module types (indexed by the search).
        counts: Copies of each type.
        task: The task (scene, waypoints, base pose, tool axis, press force).

    Raises:
        SynthesisError: A collision body of the task is not in the scene.
    """

    def __init__(
        self, modules: Sequence[ModuleData], counts: Sequence[int], task: SynthesisTask
    ) -> None:
        self.shapes = TcpShapes(modules, counts, task)  # the groups' geometry
        self.scene = self.shapes.scene
        self.poses = WristPoses.of(task)
        self.base_pose = task.base_pose
        self.press = self.shapes.press
        # (world group types, tcp group types, F and J neighbours) -> (verdict, J)
        self._memo: dict[tuple[tuple[int, ...], tuple[int, ...], int], tuple[str, int]] = {}
        self.checks = 0  # shapes built and checked (memo misses)

    def shape(self, seq: Sequence[int]) -> GroupShape | None:
        """The tcp group of the assembly of these module types (base first), or None when
        the cut claims nothing for it (:meth:`TcpShapes.shape`)."""
        return self.shapes.shape(seq)

    def _near(self, shape: GroupShape, x: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Which pairs may be deeper than their limit with the tcp group's geoms centred at
        ``x`` and turned by ``rot``: their bounding spheres overlap by more than it, and so do
        the sphere and the other geom's bounding box (MuJoCo's ``geom_aabb``, in its frame)
        along each of the box's axes; against a plane, the lowest corner of the geom's own
        box lies deeper than it. Each bounds the penetration depth from above (the depth of
        shapes is at most that of shapes holding them, at most their overlap along any axis).
        # x: (..., K, 3), rot: (..., K, 3, 3) -> (..., P) bool"""
        m, b = self.scene.model, shape.bounds
        a, need = shape.first, shape.need
        rb = m.geom_rbound[shape.geoms][a]  # (P,)
        near = np.zeros((*x.shape[:-2], len(a)), dtype=bool)
        if b.solid.size:
            i = b.solid
            xa = x[..., a[i], :] - b.centre  # (..., S, 3)
            r = rb[i]
            ball = r + m.geom_rbound[shape.second[i]] - np.linalg.norm(xa, axis=-1)
            s = np.einsum("...pj,pji->...pi", xa, b.frame)  # the centre in the box's axes
            box = np.minimum(s + r[:, None] - b.lo, b.hi - (s - r[:, None])).min(axis=-1)
            near[..., i] = np.minimum(ball, box) > need[i]
        if b.flat.size:  # a plane's rbound is 0: the height of the box's lowest corner
            i = b.flat
            turn = rot[..., a[i], :, :]  # (..., F, 3, 3)
            axes = np.einsum("...pji,pj->...pi", turn, b.up)  # the normal in the geom's axes
            centre = x[..., a[i], :] + np.einsum("...pij,pj->...pi", turn, b.box[:, :3])
            height = np.einsum("...pj,pj->...p", centre - b.point, b.up)
            height -= np.einsum("...pi,pi->...p", np.abs(axes), b.box[:, 3:])
            near[..., i] = height < -need[i]
        return near

    def _cover(self, shape: GroupShape, p: np.ndarray, R: np.ndarray) -> tuple[float, str]:
        """At tcp pose ``(p, R)`` exactly: the widest turn about the tool axis [rad] over
        which some pair stays a collision at every pose within the IK's tolerances (0: no
        pair does), and that pair."""
        m, d = self.scene.model, self.scene.data
        g = shape.geoms
        x = p + shape.position @ R.T  # (K, 3)
        rot = np.einsum("ij,kjl->kil", R, shape.rotation)  # (K, 3, 3)
        near = np.flatnonzero(self._near(shape, x, rot))
        if not near.size:
            return 0.0, ""
        d.geom_xpos[g] = x
        d.geom_xmat[g] = rot.reshape(-1, 9)
        a, h = shape.first, shape.second
        best, why = 0.0, ""
        for i in near.tolist():
            depth = -mujoco.mj_geomDistance(m, d, int(g[a[i]]), int(h[i]), 0.0, None)
            s = depth - shape.need[i]
            if s <= 0.0:
                continue
            turn = s / shape.radius[a[i]] if shape.radius[a[i]] > 0 else np.inf
            if turn > best:
                best = turn
                other = int(m.geom_bodyid[h[i]])
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, other) or "world"
                if not self.scene.is_scene(other):
                    name = f"{name} (the base's rigid group)"
                why = f"{shape.names[a[i]]} hits {name} ({depth * 1e3:.1f} mm"
        return best, why

    def _deep_at(
        self, shape: GroupShape, p: np.ndarray, R: np.ndarray, thetas: Sequence[float]
    ) -> bool:
        """Whether at every one of these turns about the tool axis [rad] some pair is deeper
        than its need (what every cover needs), the turns' bounds in one batch."""
        m, d = self.scene.model, self.scene.data
        g, a, h = shape.geoms, shape.first, shape.second
        turned = np.array([R @ _rotation_z(t) for t in thetas])  # (T, 3, 3)
        x = p + np.einsum("tij,kj->tki", turned, shape.position)  # (T, K, 3)
        rot = np.einsum("tij,kjl->tkil", turned, shape.rotation)  # (T, K, 3, 3)
        near = self._near(shape, x, rot)  # (T, P)
        need = shape.need
        for t in range(len(thetas)):
            pairs = np.flatnonzero(near[t]).tolist()
            if not pairs:
                return False
            d.geom_xpos[g] = x[t]
            d.geom_xmat[g] = rot[t].reshape(-1, 9)
            if not any(-mujoco.mj_geomDistance(m, d, int(g[a[i]]), int(h[i]), 0.0, None)
                       > need[i] for i in pairs):  # fmt: skip
                return False
        return True

    def waypoint(
        self, shape: GroupShape, p: npt.ArrayLike, R: npt.ArrayLike, free_axis: bool
    ) -> str:
        """Why every tcp pose the kinematic stage accepts for the waypoint ``(p, R)`` collides
        ("" when the test cannot tell): with a free tool axis, turns covered by intervals
        (after a few probe turns, which most waypoints already fail)."""
        fixed, xpos, xmat = shape.fixed
        d = self.scene.data
        d.geom_xpos[fixed], d.geom_xmat[fixed] = xpos, xmat
        p, R = np.asarray(p, dtype=float), np.asarray(R, dtype=float)
        if not free_axis:
            turn, why = self._cover(shape, p, R)
            return why + ")" if turn > 0 else ""
        if not self._deep_at(shape, p, R, PROBES):  # a necessary condition, cheaply
            return ""
        theta, first, what = 0.0, 0.0, ""
        for _ in range(MAX_TURNS):
            turn, why = self._cover(shape, p, R @ _rotation_z(theta))
            if turn < MIN_TURN:
                return ""
            if first == 0.0:
                first, what = turn, why
            if theta + turn >= 2 * np.pi - first:
                return f"{what} at turn 0; deeper than allowed at every turn about the tool axis)"
            theta += turn
        return ""

    def check(self, seq: Sequence[int], poses: WristPoses | None = None) -> str:
        """Why the assembly of these module types fails the collision stage at some waypoint
        of ``poses`` (default: the task's), or "" when this test cannot tell (not memoised)."""
        shape = self.shape(seq)
        if shape is None or not len(shape.first):
            return ""
        poses = poses or self.poses
        m, d = self.scene.model, self.scene.data
        g, a, h = shape.geoms, shape.first, shape.second
        x = poses.position[:, None] + np.einsum("nij,kj->nki", poses.rotation, shape.position)
        rot = np.einsum("nij,kjl->nkil", poses.rotation, shape.rotation)  # (N, K, 3, 3)
        near = self._near(shape, x, rot)  # at turn 0 (where every cover starts)  # (N, P)
        need = shape.need.tolist()
        fixed, xpos, xmat = shape.fixed
        d.geom_xpos[fixed], d.geom_xmat[fixed] = xpos, xmat
        first, second = g[a].tolist(), h.tolist()
        for n in np.flatnonzero(near.any(axis=1)).tolist():
            d.geom_xpos[g] = x[n]
            d.geom_xmat[g] = rot[n].reshape(-1, 9)
            if not any(
                -mujoco.mj_geomDistance(m, d, first[i], second[i], 0.0, None) > need[i]
                for i in np.flatnonzero(near[n]).tolist()
            ):
                continue  # nothing deep enough at turn 0: no cover starts
            why = self.waypoint(shape, poses.position[n], poses.rotation[n], poses.free_axis)
            if why:
                return (
                    f"tcp group at the pose of t={poses.times[n]:.3f} s (step {poses.steps[n]}): "
                    f"{why}"
                )
        return ""

    def reason(self, seq: Sequence[int]) -> str:
        """:meth:`check` at the task's waypoints, memoised on the (world group, tcp group)
        pair of module types."""
        split = self.shapes.split(seq)
        if split is None:
            return ""
        first_joint, last_joint = split
        key = (tuple(seq[: first_joint + 1]), tuple(seq[last_joint:]),
               min(last_joint - first_joint, 2))  # fmt: skip
        got = self._memo.get(key)
        if got is None:
            self.checks += 1
            got = self.check(seq), last_joint
            if len(self._memo) >= MEMO:
                self._memo.pop(next(iter(self._memo)))
            self._memo[key] = got
        return _moved(got[0], got[1], last_joint)

    def __repr__(self) -> str:
        n = len(self.poses.steps)
        return f"TcpGroup({self.scene!r}, waypoints={n}, memo={len(self._memo)})"
