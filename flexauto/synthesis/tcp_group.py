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
tcp group) pair of an assembly, the tcp group's geoms in the tcp frame; the verdict is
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

import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.assembly.arm import press_depth
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.ik import POSITION_TOL, ROTATION_TOL
from flexauto.backends.collision import TOUCH_TOLERANCE
from flexauto.geometry import SE3
from flexauto.modules.data import ModuleData
from flexauto.synthesis.candidate import task_press_force
from flexauto.synthesis.rest import REST_MARGIN, RestScene
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.wrist import FLOAT_SLACK, WristPoses, chain_to

__all__ = ["TCP_MARGIN", "GroupShape", "TcpGroup"]

TCP_MARGIN = REST_MARGIN  # [m]: a contact must be this much deeper than its limit to count
MAX_TURNS = 512  # coverage intervals tried per waypoint before giving up (no cut)
MIN_TURN = 1e-4  # [rad]: an interval narrower than this ends the attempt (no cut)
PROBES = tuple(np.pi * k / 4 for k in (4, 2, 6, 1, 3, 5, 7))  # [rad]: tried before covering
MEMO = 1 << 16  # verdicts kept (distinct world group and tcp group pairs)


class PairBounds(NamedTuple):
    """The other geoms of the pairs, for the depth bounds (world axes, fixed while checked).

    Attributes:
        solid: Pairs whose other geom is not a plane.  # (S,)
        centre: Their other geom's centre [m].  # (S, 3)
        frame: Its axes (columns).  # (S, 3, 3)
        lo: Its bounding box's low corner in those axes, about the centre [m].  # (S, 3)
        hi: The high corner [m].  # (S, 3)
        flat: Pairs whose other geom is a plane.  # (F,)
        point: A point of the plane [m].  # (F, 3)
        up: Its normal.  # (F, 3)
        box: The tcp group geom's bounding box in its own frame (centre, half sizes).  # (F, 6)
    """

    solid: np.ndarray
    centre: np.ndarray
    frame: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    flat: np.ndarray
    point: np.ndarray
    up: np.ndarray
    box: np.ndarray

    @classmethod
    def of(
        cls, m: mujoco.MjModel, d: mujoco.MjData, mine: np.ndarray, first: np.ndarray,
        second: np.ndarray,
    ) -> PairBounds:  # fmt: skip
        """The bounds of the pairs ``(mine[first], second)`` with ``d`` as placed."""
        plane = m.geom_type[second] == mujoco.mjtGeom.mjGEOM_PLANE
        solid, flat = np.flatnonzero(~plane), np.flatnonzero(plane)
        h, f = second[solid], second[flat]
        box = m.geom_aabb[h]
        return cls(
            solid, d.geom_xpos[h].copy(), d.geom_xmat[h].reshape(-1, 3, 3).copy(),
            box[:, :3] - box[:, 3:], box[:, :3] + box[:, 3:], flat, d.geom_xpos[f].copy(),
            d.geom_xmat[f].reshape(-1, 3, 3)[:, :, 2].copy(), m.geom_aabb[mine[first[flat]]],
        )  # fmt: skip


@dataclass(frozen=True, eq=False)
class GroupShape:
    """The geoms rigid with the tcp of one assembly and the geoms they may hit.

    Attributes:
        geoms: The tcp group's collision geoms (ids in the :class:`TcpGroup`'s model).  # (K,)
        position: Their centres in the tcp frame [m].  # (K, 3)
        rotation: Their orientations in the tcp frame.  # (K, 3, 3)
        reach: Farthest distance of a point of each from the tcp [m] (bounding sphere).  # (K,)
        radius: Farthest distance of a point of each from the tool axis [m].  # (K,)
        first: Per pair, the tcp group geom (index into ``geoms``).  # (P,)
        second: Per pair, the other geom (scene or world group, model id).  # (P,)
        limit: Per pair, how deep a contact may be without being a collision [m].  # (P,)
        fixed: The world group's geoms and their world poses (centre, 3x3 orientation).
        names: Per tcp group geom, its body as the assembled model names it (``m<k>_<body>``).
        bounds: What the depth bounds of the pairs need of the other geoms (they do not move).
    """

    geoms: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    reach: np.ndarray
    radius: np.ndarray
    first: np.ndarray
    second: np.ndarray
    limit: np.ndarray
    fixed: tuple[np.ndarray, np.ndarray, np.ndarray]
    names: tuple[str, ...]
    bounds: PairBounds

    @functools.cached_property
    def need(self) -> np.ndarray:
        """Per pair, the depth at a tcp pose beyond which the pair collides at every pose
        within the IK's tolerances of it: the limit, plus the farthest a point of the tcp
        group's geom can move (``POSITION_TOL + reach ROTATION_TOL``), ``TCP_MARGIN`` and
        rounding [m].  # (P,)"""
        move = POSITION_TOL + self.reach * ROTATION_TOL + FLOAT_SLACK + TCP_MARGIN  # (K,)
        return self.limit + move[self.first]

    def __repr__(self) -> str:
        return f"GroupShape(geoms={len(self.geoms)}, pairs={len(self.first)})"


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
        self.modules = list(modules)
        self.counts = tuple(counts)
        self.scene = RestScene(modules, counts, task)
        self.poses = WristPoses.of(task)
        self.base_pose = task.base_pose
        self.press = task_press_force(task)
        # (world group types, tcp group types, F and J neighbours) -> (verdict, J)
        self._memo: dict[tuple[tuple[int, ...], tuple[int, ...], int], tuple[str, int]] = {}
        m = self.scene.model
        self._ct, self._ca = m.geom_contype, m.geom_conaffinity
        self.checks = 0  # shapes built and checked (memo misses)
        self._core = self._cores()  # sphere geom -> centre of its core ball in its body [m]

    def _cores(self) -> dict[int, np.ndarray]:
        """The core balls of the bodies a joint module's last arm joint turns against.

        A sphere geom (centre ``c``, radius ``r``) on the body that carries the module's last
        joint contains the ball about the foot ``f`` of ``c`` on that joint's axis of radius
        ``r - |c - f|``, and a turn about the axis keeps it there: once the joint is an
        arm's last, that ball is fixed in the tcp frame. The geom's size and bounding radius
        in this group's own model become the ball's (the model serves nothing else); returns
        each one's ``f`` in its body frame."""
        rs, m, d = self.scene, self.scene.model, self.scene.data
        out: dict[int, np.ndarray] = {}
        for t, module in enumerate(self.modules):
            conn = module.connector("distal")
            chain = chain_to(module, conn.body) if conn is not None else []
            if module.kind == "eef" or not chain or chain[-1].kind != "revolute":
                continue
            last = chain[-1]
            carrier = [b.name for b in module.bodies if chain_to(module, b.name) == chain[:-1]]
            for c in range(self.counts[t]):
                rs.place(t, c, 0, SE3.identity(), 0)
                mujoco.mj_kinematics(m, d)
                jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, rs.prefix(t, c) + last.name)
                anchor, axis = d.xanchor[jid].copy(), d.xaxis[jid].copy()
                for name in carrier:
                    bid = rs.body_id(t, c, name)
                    for g in rs.geoms(t, c).tolist():
                        if (
                            m.geom_bodyid[g] != bid
                            or m.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE
                        ):
                            continue
                        x = d.geom_xpos[g]
                        f = anchor + float((x - anchor) @ axis) * axis
                        r = float(m.geom_size[g, 0]) - float(np.linalg.norm(x - f))
                        if r <= 0.0:
                            continue
                        m.geom_size[g, 0] = m.geom_rbound[g] = r
                        R = d.xmat[bid].reshape(3, 3)
                        out[g] = R.T @ (f - d.xpos[bid])
                rs.park(t, c)
        return out

    # -- the group of one assembly -----------------------------------------------------------

    def _split(self, seq: Sequence[int]) -> tuple[int, int] | None:
        """The first and last module with arm joints, or None when nothing is claimed."""
        joint = [k for k, t in enumerate(seq) if self.modules[t].kind != "eef"
                 and any(not j.passive for j in self.modules[t].joints)]  # fmt: skip
        if not joint:
            return None
        for t in seq[:-1]:
            if any(j.passive for j in self.modules[t].joints):
                return None  # a held joint outside the tool: its value is not known here
        tool = self.modules[seq[-1]]
        if tool.tcp is None or any(not j.passive for j in chain_to(tool, tool.tcp[0])):
            return None  # fingers on the tcp chain: open or closed
        return joint[0], joint[-1]

    def shape(self, seq: Sequence[int]) -> GroupShape | None:
        """The tcp group of the assembly of these module types (base first), or None when
        the cut claims nothing for it."""
        split = self._split(seq)
        if split is None:
            return None
        first_joint, last_joint = split
        rs, mods = self.scene, self.modules
        copies = []
        seen: dict[int, int] = {}
        for t in seq:
            seen[t] = seen.get(t, -1) + 1
            copies.append(seen[t])
        frame, joints, placed = self.base_pose, 0, []
        for k, t in enumerate(seq):
            if k <= first_joint or k >= last_joint:
                rs.place(t, copies[k], k, frame, joints)
                placed.append(k)
            frame, joints = frame @ rs.info[t].through, joints + rs.info[t].joints
        tool_t, tool_c = seq[-1], copies[-1]
        tool = mods[tool_t]
        depth = press_depth(Assembly(tuple(mods[t] for t in seq)), self.press, clamp=True)
        tip_limit = TOUCH_TOLERANCE
        for j in tool.joints:
            if j.passive:
                value = j.upper - (depth if j.stiffness > 0 else 0.0)
                rs.set_joint(tool_t, tool_c, j.name, value)
                if j.kind == "prismatic" and j in chain_to(tool, tool.tcp[0]):  # type: ignore[index]
                    tip_limit = max(value - j.lower, TOUCH_TOLERANCE)
        m, d = rs.model, rs.data
        try:
            mujoco.mj_kinematics(m, d)
            body, local = tool.tcp  # type: ignore[misc]
            bid = rs.body_id(tool_t, tool_c, body)
            tcp = SE3(d.xmat[bid].reshape(3, 3), d.xpos[bid]) @ local
            mine, pos_of = self._bodies(seq, copies, first_joint, last_joint)
            return self._shape(seq, copies, tcp, mine, pos_of, first_joint, last_joint, tip_limit)
        finally:
            for k in placed:
                rs.park(seq[k], copies[k])
            for j in tool.joints:
                if j.passive:
                    rs.set_joint(tool_t, tool_c, j.name, rs.info[tool_t].rest_q[j.name])

    def _bodies(
        self, seq: Sequence[int], copies: Sequence[int], first_joint: int, last_joint: int
    ) -> tuple[dict[int, bool], dict[int, int]]:
        """Bodies of the two groups (body id -> True for the tcp group, False for the world
        group) and each one's module position."""
        rs, mods = self.scene, self.modules
        group: dict[int, bool] = {}
        pos_of: dict[int, int] = {}
        n = len(seq)
        for k, t in enumerate(seq):
            module = mods[t]
            if first_joint < k < last_joint:
                continue
            conn = module.connector("distal")
            exit_chain = chain_to(module, conn.body) if conn is not None else []
            tcp_chain = chain_to(module, module.tcp[0]) if module.tcp is not None else []
            for b in module.bodies:
                chain = chain_to(module, b.name)
                if k == n - 1:  # the tool: rigid with the tcp but for its held joints
                    side: bool | None = True if chain == tcp_chain[: len(chain)] else None
                elif k == last_joint:  # the distal side of the last joint module, the core
                    side = True if chain and chain in (exit_chain, exit_chain[:-1]) else None
                elif k < first_joint or (k == first_joint and not chain):
                    side = False  # before the first joint: welded to the world
                else:
                    side = not chain or None  # links (no joint) after the last joint module
                if side is not None:
                    bid = rs.body_id(t, copies[k], b.name)
                    group[bid], pos_of[bid] = side, k
        return group, pos_of

    def _shape(
        self,
        seq: Sequence[int],
        copies: Sequence[int],
        tcp: SE3,
        group: dict[int, bool],
        pos_of: dict[int, int],
        first_joint: int,
        last_joint: int,
        tip_limit: float,
    ) -> GroupShape:
        rs = self.scene
        m, d = rs.model, rs.data
        gb = m.geom_bodyid
        every = np.concatenate([rs.geoms(t, copies[k]) for k, t in enumerate(seq)
                                if k <= first_joint or k >= last_joint])  # fmt: skip
        last_t, last_c = seq[last_joint], copies[last_joint]
        conn = self.modules[last_t].connector("distal")
        exit_body = rs.body_id(last_t, last_c, conn.body) if conn is not None else -1
        # the last joint module's bodies carrying its last joint: only their core balls
        mine = np.array([g for g in every if group.get(int(gb[g])) is True
                         and (pos_of[int(gb[g])] != last_joint or gb[g] == exit_body
                              or g in self._core)], dtype=int)  # fmt: skip
        fixed = np.array([g for g in every if group.get(int(gb[g])) is False], dtype=int)
        inv = tcp.inverse()
        R0 = inv.rotation
        centre = d.geom_xpos[mine].copy()
        for i, g in enumerate(mine.tolist()):
            if g in self._core and gb[g] != exit_body:
                b = int(gb[g])
                centre[i] = d.xpos[b] + d.xmat[b].reshape(3, 3) @ self._core[g]
        position = (R0 @ centre.T).T + inv.translation
        rotation = np.einsum("ij,kjl->kil", R0, d.geom_xmat[mine].reshape(-1, 3, 3))
        rb = m.geom_rbound[mine]
        reach = np.linalg.norm(position, axis=1) + rb
        radius = np.hypot(position[:, 0], position[:, 1]) + rb
        tool_t, tool_c = seq[-1], copies[-1]
        tip = rs.body_id(tool_t, tool_c, rs.info[tool_t].tip) if rs.info[tool_t].tip else -1
        first, second, limit = [], [], []
        ct, ca = self._ct, self._ca
        for a, g in enumerate(mine):
            p = pos_of[int(gb[g])]
            for h in rs.scene_geoms:
                if ct[g] & ca[h] or ct[h] & ca[g]:
                    first.append(a)
                    second.append(int(h))
                    limit.append(tip_limit if int(gb[g]) == tip else TOUCH_TOLERANCE)
            for h in fixed:
                if abs(pos_of[int(gb[h])] - p) >= 2 and (ct[g] & ca[h] or ct[h] & ca[g]):
                    first.append(a)
                    second.append(int(h))
                    limit.append(TOUCH_TOLERANCE)
        names = tuple(f"m{pos_of[int(gb[g])]}_{rs.owner(int(gb[g]))}" for g in mine)
        pair_a, pair_h = np.array(first, dtype=int), np.array(second, dtype=int)
        return GroupShape(
            mine, position, rotation, reach, radius, pair_a, pair_h, np.array(limit),
            (fixed, d.geom_xpos[fixed].copy(), d.geom_xmat[fixed].copy()), names,
            PairBounds.of(m, d, mine, pair_a, pair_h),
        )  # fmt: skip

    # -- the verdict -------------------------------------------------------------------------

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
        split = self._split(seq)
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
