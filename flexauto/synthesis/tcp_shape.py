"""The tcp group of one assembly: the geoms rigid with the tcp, in the tcp frame, and the pairs
they may hit, as the ``tcp collision`` cut (:mod:`flexauto.synthesis.tcp_group`) checks them.

The tcp group is everything after an arm's last joint (the distal body of the last joint
module, the links after it, the flange and the tool, with its held joints where the kinematic
stage holds them), plus the *core balls* of the spheres on the body the last joint turns
against; the world group is the base and what precedes the first joint. The pairs between
them and with the scene follow :class:`~flexauto.backends.collision.CollisionRules` (the
module doc of :mod:`flexauto.synthesis.tcp_group` lists which count, and how deep).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from flexauto.assembly.arm import press_depth
from flexauto.assembly.assembly import Assembly
from flexauto.backends.collision import TOUCH_TOLERANCE
from flexauto.geometry import SE3
from flexauto.modules.data import ModuleData
from flexauto.synthesis.candidate import task_press_force
from flexauto.synthesis.centre_chain import chain_to
from flexauto.synthesis.rest import RestScene
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.tcp_pairs import TCP_MARGIN, GroupShape, PairBounds

__all__ = ["TCP_MARGIN", "GroupShape", "PairBounds", "TcpShapes"]


class TcpShapes:
    """The tcp groups of assemblies of one module set for one task (built, not memoised).

    Args:
        modules: The set's module types (indexed by the search).
        counts: Copies of each type.
        task: The task (scene, base pose, press force).

    Raises:
        SynthesisError: A collision body of the task is not in the scene.
    """

    def __init__(
        self, modules: Sequence[ModuleData], counts: Sequence[int], task: SynthesisTask
    ) -> None:
        self.modules = list(modules)
        self.counts = tuple(counts)
        self.scene = RestScene(modules, counts, task)
        self.base_pose = task.base_pose
        self.press = task_press_force(task)
        m = self.scene.model
        self._ct, self._ca = m.geom_contype, m.geom_conaffinity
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

    def split(self, seq: Sequence[int]) -> tuple[int, int] | None:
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
        split = self.split(seq)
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

    def __repr__(self) -> str:
        return f"TcpShapes({self.scene!r})"
