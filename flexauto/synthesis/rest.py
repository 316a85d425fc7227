"""Partial assemblies at rest in the task's scene: the ``rest collision`` cut of the search.

Every run starts at rest (every arm joint at 0, the tool unloaded) and every start-up route
the collision stage tries begins with that configuration
(:func:`flexauto.control.startup.first_collision` checks it first), so an assembly whose rest
configuration collides under :class:`~flexauto.backends.collision.CollisionRules` can never
pass the collision stage. At rest a module's pose depends only on the modules before it,
and adding modules distal to it moves nothing and removes no checked pair, so a prefix that
collides at rest condemns its whole subtree.

:class:`RestScene` is one MuJoCo model holding the task's scene and every module of the set
(each copy on a free joint, built from the same fragments as the assembler's models, so the
geoms are identical). The search places the modules of the prefix at their rest poses and asks
whether the newest one collides. MuJoCo's own narrow phase measures the depth; which pairs
count is decided here exactly as the assembled model and the rules decide it:

* robot against robot: not within one module or between neighbours (the assembler's
  exclusions), not within one rigid group and not between consecutive rigid groups when
  neither is the world's (MuJoCo's ``filterparent``), both on the chain to the tcp (a tool's
  fingers are left out: a cut only has to be sure);
* robot against scene: the robot body moves (a joint lies between it and the world), the
  scene body is a collision body of the task (the same ``scene_body_mask`` rule), the tool's tip
  may press as deep as its slide can travel at rest;
* deeper than ``TOUCH_TOLERANCE`` plus ``REST_MARGIN`` (rounding of the poses; MuJoCo's
  convex solvers are accurate far below it).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from flexauto.backends.collision import TOUCH_TOLERANCE, scene_body_mask
from flexauto.errors import BackendError, SynthesisError
from flexauto.geometry import SE3
from flexauto.modules.data import ModuleData
from flexauto.synthesis.collision import collision_bodies_error
from flexauto.synthesis.rest_model import PARK, RestModule, add_copies, give_mass, scene_spec
from flexauto.synthesis.task import SynthesisTask

__all__ = ["REST_MARGIN", "RestModule", "RestScene"]

REST_MARGIN = 1e-5  # [m]: a contact must be this much deeper than the tolerance to count


class RestScene:
    """The task's scene with every module copy of a set on a free joint (see the module doc).

    Args:
        modules: The set's module types, in search order.
        counts: Copies of each type.
        task: The task (scene file, frames, collision bodies, base pose).

    Raises:
        SynthesisError: A collision body of the task is not in the scene.
    """

    def __init__(
        self, modules: Sequence[ModuleData], counts: Sequence[int], task: SynthesisTask
    ) -> None:
        spec = scene_spec(task)
        self.base_pose = task.base_pose
        self.info = [RestModule.of(m) for m in modules]
        self._copies = add_copies(spec, modules, counts)  # per type, each copy's body prefix
        give_mass(spec.worldbody)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        robot = np.zeros(m.nbody, dtype=bool)
        # per body: (type, copy, module body name); per copy: qpos of its free joint
        self._owner: dict[int, tuple[int, int, str]] = {}
        self._free: dict[tuple[int, int], int] = {}
        self._inner: dict[tuple[int, int], list[tuple[int, float]]] = {}
        self._joint_adr: dict[tuple[int, int, str], int] = {}  # (type, copy, joint) -> qpos
        self._body_id: dict[tuple[int, int, str], int] = {}  # (type, copy, body) -> body id
        for i, (module, prefixes) in enumerate(zip(modules, self._copies, strict=True)):
            for c, prefix in enumerate(prefixes):
                hid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, prefix + "holder")
                robot[hid] = True
                self._free[i, c] = int(m.jnt_qposadr[m.body_jntadr[hid]])
                for b in module.bodies:
                    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, prefix + b.name)
                    robot[bid] = True
                    self._owner[bid] = (i, c, b.name)
                    self._body_id[i, c, b.name] = bid
                inner = []
                for j in module.joints:
                    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, prefix + j.name)
                    inner.append((int(m.jnt_qposadr[jid]), self.info[i].rest_q[j.name]))
                    self._joint_adr[i, c, j.name] = int(m.jnt_qposadr[jid])
                self._inner[i, c] = inner
        try:
            self._scene = scene_body_mask(m, robot, task.collision_bodies, ())
        except BackendError as exc:  # as SceneModel.build says it
            raise SynthesisError(collision_bodies_error(task.source, task.scene_xml, exc)) from None
        colliding = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        gb = m.geom_bodyid
        self._geoms = {  # per copy: its collision geoms
            key: np.flatnonzero(colliding & np.isin(gb, [b for b, o in self._owner.items()
                                                          if o[:2] == key]))
            for key in self._free
        }  # fmt: skip
        self._scene_geoms = np.flatnonzero(colliding & self._scene[gb])
        self._placed: dict[tuple[int, int], tuple[int, int]] = {}  # copy -> (position, joints)
        self._park_all()

    def _park_all(self) -> None:
        """Every copy parked, its joints at their rest values."""
        for i, c in self._free:
            self.park(i, c)
            for qadr, value in self._inner[i, c]:
                self.data.qpos[qadr] = value

    def place(self, kind: int, copy: int, position: int, frame: SE3, joints: int) -> None:
        """Put copy ``copy`` of module type ``kind`` at ``position`` in the sequence.

        Args:
            frame: Its entry frame in the world (the previous exit, or the base pose).
            joints: Joints on the chain before it (0: it hangs on the world rigidly).
        """
        adr = self._free[kind, copy]
        self.data.qpos[adr : adr + 3] = frame.translation
        self.data.qpos[adr + 3 : adr + 7] = frame.quaternion
        self._placed[kind, copy] = (position, joints)

    def park(self, kind: int, copy: int) -> None:
        """Take a copy out of the sequence again."""
        adr = self._free[kind, copy]
        self.data.qpos[adr : adr + 7] = [PARK * (1 + kind + 0.01 * copy), PARK, PARK, 1, 0, 0, 0]
        self._placed.pop((kind, copy), None)

    def set_joint(self, kind: int, copy: int, joint: str, value: float) -> None:
        """Set one joint of a copy (its value at rest until set otherwise) [rad] or [m]."""
        self.data.qpos[self._joint_adr[kind, copy, joint]] = value

    def body_id(self, kind: int, copy: int, body: str) -> int:
        """The MuJoCo body id of a copy's body."""
        return self._body_id[kind, copy, body]

    def geoms(self, kind: int, copy: int) -> np.ndarray:
        """The collision geoms of a copy (MuJoCo ids).  # (k,)"""
        return self._geoms[kind, copy]

    def prefix(self, kind: int, copy: int) -> str:
        """The name prefix of a copy's bodies and joints in :attr:`model`."""
        return self._copies[kind][copy]

    def owner(self, body: int) -> str:
        """The module body name of a copy's MuJoCo body."""
        return self._owner[body][2]

    @property
    def scene_geoms(self) -> np.ndarray:
        """The collision geoms of the task's collision bodies (the floor included).  # (k,)"""
        return self._scene_geoms

    def is_scene(self, body: int) -> bool:
        """Whether a MuJoCo body is a collision body of the task's scene."""
        return bool(self._scene[body])

    def collision(self, kind: int, copy: int) -> str:
        """Empty if the placed copy touches nothing the rules count at rest, else the
        collision (named as in the assembled model: ``m<position>_<body>``).

        Only pairs MuJoCo's collision filter (``contype`` / ``conaffinity``) lets through and
        whose bounding spheres overlap by more than the limit are measured, each with
        MuJoCo's narrow phase (``mj_geomDistance``).
        """
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mine = self._geoms[kind, copy]
        others = [self._scene_geoms]
        pos = self._placed[kind, copy][0]
        others += [self._geoms[key] for key, (p, _) in self._placed.items() if abs(p - pos) >= 2]
        theirs = np.concatenate(others)
        if mine.size == 0 or theirs.size == 0:
            return ""
        limit = TOUCH_TOLERANCE + REST_MARGIN
        x, r = d.geom_xpos, m.geom_rbound
        gap = np.linalg.norm(x[mine][:, None] - x[theirs][None], axis=-1)
        gap -= r[mine][:, None] + r[theirs][None]
        plane = m.geom_type[theirs] == mujoco.mjtGeom.mjGEOM_PLANE  # rbound 0: unbounded
        near = (gap < -limit) | plane[None]
        ct, ca, gb = m.geom_contype, m.geom_conaffinity, m.geom_bodyid
        for a, b in zip(*np.nonzero(near), strict=True):
            g1, g2 = int(mine[a]), int(theirs[b])
            if not (ct[g1] & ca[g2] or ct[g2] & ca[g1]):
                continue
            depth = -mujoco.mj_geomDistance(m, d, g1, g2, 0.0, None)
            if depth <= limit:
                continue
            why = self._counts(self._owner[int(gb[g1])], int(gb[g2]), depth)
            if why:
                return why
        return ""

    def _counts(self, own: tuple[int, int, str], other: int, depth: float) -> str:
        """Why a contact of the new copy's body ``own`` with body ``other`` is a collision."""
        i, c, body = own
        pos, before = self._placed[i, c]
        inner = self.info[i].group[body]
        me = f"m{pos}_{body}"
        mm = f"({depth * 1e3:.1f} mm)"
        if self._scene[other]:
            if before + (inner or 0) == 0:  # no joint between it and the world
                return ""  # welded to the world: not checked against the scene
            if body == self.info[i].tip and depth <= max(self.info[i].tip_travel, TOUCH_TOLERANCE):
                return ""
            name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, other) or "world"
            return f"at rest (every arm joint 0) {me} hits scene body {name} {mm}"
        them = self._owner.get(other)
        if them is None or (them[0], them[1]) not in self._placed or inner is None:
            return ""
        j, k, body2 = them
        pos2, before2 = self._placed[j, k]
        inner2 = self.info[j].group[body2]
        if inner2 is None or abs(pos - pos2) < 2:
            return ""  # fingers, or the assembler's exclusions (one module, neighbours)
        g1, g2 = before + inner, before2 + inner2
        if g1 == g2 or (g1 and g2 and abs(g1 - g2) == 1):
            return ""  # MuJoCo never checks one rigid group or consecutive ones
        first, second = sorted(((pos, me), (pos2, f"m{pos2}_{body2}")))
        return f"at rest (every arm joint 0) self-collision between {first[1]} and {second[1]} {mm}"

    def __repr__(self) -> str:
        return f"RestScene(bodies={self.model.nbody}, geoms={self.model.ngeom})"
