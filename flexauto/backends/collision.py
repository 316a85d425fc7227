"""The one collision rule set: a robot configuration has one verdict everywhere.

Synthesis' collision stage, ``flexauto check``, the start-up planner and the run's collision
metric all ask :class:`CollisionRules` about a configuration of the robot in its world (the
robot placed in the scene at the task's frames). MuJoCo's collision detection finds the
contacts; the rules decide which of them are collisions:

- **Pairs.** Robot against robot (the assembler already excludes pairs within a module and
  between neighbouring modules, so these are non-adjacent modules): self-collision. A moving
  robot body against a scene collision body: collision. Bodies welded to the world (the base,
  mounted on the scene) are not checked against the scene. Everything else (scene against
  scene, the manipulated object) is not a collision.
- **Scene collision bodies.** The world's own geoms (the floor: the twin has it, and a
  start-up branch through it wrecks the run) and the task's ``[scene] collision_bodies``
  with the bodies below them; without a list, every body that is not the robot's or the
  manipulated object's.
- **Tolerances.** A contact is a collision when the bodies penetrate deeper than
  ``TOUCH_TOLERANCE`` (1 mm: touching is not colliding). The tool's tip touching the workpiece
  is the task itself: it may penetrate as deep as the tool's spring slide can still travel at
  that configuration (``q_slide − lower``).

A check costs one ``mj_kinematics`` + ``mj_collision`` and a few array look-ups: contacts are
read from MuJoCo's contact arrays (``data.contact.geom`` / ``dist``), never by iterating
``data.contact`` objects (about 180 µs even when empty in mujoco 4.0.1). Where many
configurations are checked, :meth:`CollisionRules.compile` builds the rules on a
collision-only model instead (``flexauto/backends/collision_pairs.py``: no visual geoms, only
the pairs counted here as explicit pairs, no broad phase): the same verdicts, about a fifth
fewer instructions per check on the IMPROV robots. Synthesis' collision stage checks on it.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import compile_spec
from flexauto.backends.collision_pairs import (
    IGNORED,
    ROBOT,
    SCENE,
    WELDED,
    collision_spec,
    counted_pairs,
    pairs_only,
)
from flexauto.errors import BackendError

__all__ = ["TOUCH_TOLERANCE", "CollisionCheck", "CollisionRules", "scene_body_mask"]

TOUCH_TOLERANCE = 1e-3  # [m]: contacts shallower than this are touching, not colliding

_kinematics, _collision = mujoco.mj_kinematics, mujoco.mj_collision  # (one look-up, not two)


@dataclass(frozen=True, eq=False)
class CollisionRules:
    """The collision verdict of robot configurations in one compiled world.

    Attributes:
        model: The compiled world (robot in scene), or its collision-only model
            (:meth:`compile`).
        qpos: qpos address of each robot joint, model order.  # (nq_robot,)
        role: Role of each geom: 0 ignored, 1 moving robot, 2 robot welded to the world,
            3 scene collision body.  # (ngeom,)
        tip: Whether each geom belongs to the tool's tip body (the body of the ``tcp`` site).
            # (ngeom,)
        spring: Index of the tool's spring slide in the robot ``q`` (-1: rigid tool).
        spring_lower: Its lower limit [m] (the end of its travel).
    """

    model: mujoco.MjModel
    qpos: np.ndarray
    role: np.ndarray
    tip: np.ndarray
    spring: int
    spring_lower: float

    @classmethod
    def build(
        cls,
        model: mujoco.MjModel,
        assembly: Assembly,
        scene_bodies: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
    ) -> CollisionRules:
        """The rules for ``assembly`` in the compiled ``model``.

        Args:
            model: The world holding the assembly's bodies and joints (``m<k>_...``).
            assembly: The assembly.
            scene_bodies: The scene's collision bodies (``[scene] collision_bodies``); None:
                every body that is neither the robot's nor in ``exclude``.
            exclude: Bodies (with the bodies below them) that are never collision bodies when
                no list is given, e.g. the task's manipulated ``object``.

        Raises:
            BackendError: A named body is not in the model.
        """
        robot_body = np.zeros(model.nbody, dtype=bool)
        for k, module in enumerate(assembly.modules):
            for b in module.bodies:
                robot_body[_body_id(model, assembly.prefix(k) + b.name, "robot body")] = True
        scene = scene_body_mask(model, robot_body, scene_bodies, exclude)
        gb = model.geom_bodyid
        role = np.full(model.ngeom, IGNORED, dtype=np.int8)
        role[scene[gb]] = SCENE
        role[robot_body[gb]] = ROBOT
        role[robot_body[gb] & (model.body_weldid[gb] == 0)] = WELDED
        tcp = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        tip = gb == (model.site_bodyid[tcp] if tcp >= 0 else -1)
        spring, lower = -1, 0.0
        for i, info in enumerate(assembly.joints):
            j = info.joint
            if j.passive and j.kind == "prismatic" and info.on_tcp_chain:
                spring, lower = i, float(j.lower)
        jid = [_joint_id(model, info.name) for info in assembly.joints]
        qpos = np.array([model.jnt_qposadr[j] for j in jid], dtype=int)
        return cls(model, qpos, role, tip, spring, lower)

    @classmethod
    def compile(
        cls,
        spec: mujoco.MjSpec,
        assembly: Assembly,
        scene_bodies: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
        what: str = "world",
    ) -> CollisionRules:
        """The rules for ``assembly`` in a collision-only model compiled from the world's
        ``spec`` (consumed): the same verdicts as :meth:`build` on the full world, from the
        collision geoms alone and only the pairs the rules count (``collision_pairs``).

        ``model`` is then that collision-only model (make the scratch ``MjData`` from it);
        it is not for simulation. A spec with explicit pairs of its own is compiled whole.
        Build the spec without the modules' visual geoms (``world_spec(..., visual=False)``,
        ``assembly_spec(..., visual=False)``): deleting them from a spec costs more than
        compiling (about 0.15 ms each); the two compiles then cost about what the full
        world's one does.

        Args:
            spec: The world's spec (robot in scene), not compiled yet.
            assembly: The assembly in it.
            scene_bodies: As for :meth:`build`.
            exclude: As for :meth:`build`.
            what: What the spec is, for the compiler's error message.

        Raises:
            ModelError: MuJoCo rejected the model.
            BackendError: A named body is not in the model.
        """
        if not collision_spec(spec):
            return cls.build(compile_spec(spec, what), assembly, scene_bodies, exclude)
        dynamic = compile_spec(spec, what)
        rules = cls.build(dynamic, assembly, scene_bodies, exclude)
        pairs_only(spec, dynamic, counted_pairs(dynamic, rules.role))
        model = compile_spec(spec, what)
        if model.ngeom != dynamic.ngeom or not np.array_equal(
            model.jnt_qposadr, dynamic.jnt_qposadr
        ):  # SHOULD NOT OCCUR: the same spec, only pairs added
            raise BackendError(
                f"{what}: the collision-only model has {model.ngeom} geoms and qpos addresses "
                f"{model.jnt_qposadr.tolist()}, the compiled world {dynamic.ngeom} and "
                f"{dynamic.jnt_qposadr.tolist()} (adding pairs must keep both)"
            )
        return cls(model, rules.qpos, rules.role, rules.tip, rules.spring, rules.spring_lower)

    def tip_tolerance(self, q: np.ndarray) -> float:
        """How deep the tool's tip may press into the scene at robot configuration ``q`` [m]."""
        if self.spring < 0:
            return TOUCH_TOLERANCE
        return max(float(q[self.spring]) - self.spring_lower, TOUCH_TOLERANCE)

    def verdict(self, q: npt.ArrayLike, data: mujoco.MjData) -> str:
        """Empty if robot configuration ``q`` (model order, tool joints included) is free,
        else the first collision, named.  # q: (nq_robot,)

        ``data`` is a scratch ``MjData`` of :attr:`model` (its ``qpos`` is overwritten).
        """
        m = self.model
        data.qpos[self.qpos] = q  # (numpy converts any array-like; no copy made first)
        _kinematics(m, data)
        _collision(m, data)
        n = data.ncon
        if n == 0:
            return ""
        views = self._views.get(id(data))  # (inline: the common case costs one look-up)
        if views is None or views[1] is None or views[2] is None:
            dist, geom = self._contacts(data)
        else:
            dist, geom = views[1], views[2]
        dists = dist[:n].tolist()
        if min(dists) >= -TOUCH_TOLERANCE:  # only touching
            return ""
        role, tip = self._lists
        tip_tol = -1.0
        # plain lists: with a handful of contacts a scalar loop beats numpy's per-call cost
        for i, dist_i in enumerate(dists):
            if dist_i >= -TOUCH_TOLERANCE:
                continue
            g1, g2 = geom[i].tolist()
            r1, r2 = role[g1], role[g2]
            if r1 != SCENE and r2 != SCENE:
                if r1 != IGNORED and r2 != IGNORED:
                    return self._say(g1, g2, -dist_i, "self")
                continue
            if r1 == ROBOT or r2 == ROBOT:  # the other is a scene body
                if tip[g1] or tip[g2]:
                    if tip_tol < 0:
                        tip_tol = self.tip_tolerance(np.asarray(q, dtype=float))
                    if -dist_i <= tip_tol:
                        continue
                return self._say(g1, g2, -dist_i, "scene")
        return ""

    def _contacts(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The distance and the geom pair of ``data``'s contacts, ``ncon >= 1`` of them (read
        the first ``ncon`` rows).  # (>= ncon,), (>= ncon, 2)

        Each ``data.contact`` field read builds a new view (about 0.5-1 us each); MuJoCo keeps
        the contacts at the start of ``data``'s arena (``d->contact = d->arena``), so two
        strided views over the whole arena, made once per ``data`` and checked against
        ``data.contact`` then, serve every later call. Where the check fails (another
        layout), the fields are read each call.
        """
        views = self._views
        entry = views.get(id(data))
        if entry is None or entry[0] is not data:
            entry = (data, *_arena_views(data))
            if len(views) >= 8:  # scratch datas of one model: a handful; never grow
                views.clear()
            views[id(data)] = entry
        if entry[1] is None or entry[2] is None:
            contact = data.contact
            return contact.dist, contact.geom
        return entry[1], entry[2]

    def _say(self, g1: int, g2: int, depth: float, kind: str) -> str:
        text = self._said.get((g1, g2, kind))
        if text is None:
            body, name = self._names
            n1, n2 = name[body[g1]], name[body[g2]]
            if kind == "self":
                text = f"self-collision between {n1} and {n2}"
            else:
                robot, other = (n1, n2) if self._role[g1] == ROBOT else (n2, n1)
                text = f"{robot} hits scene body {other}"
            self._said[(g1, g2, kind)] = text
        return f"{text} ({depth * 1e3:.1f} mm)"

    @functools.cached_property
    def _views(self) -> dict[int, tuple[mujoco.MjData, np.ndarray | None, np.ndarray | None]]:
        """Per scratch ``MjData`` (by id, the data kept beside): its arena views."""
        return {}

    @functools.cached_property
    def _said(self) -> dict[tuple[int, int, str], str]:
        """The message of each colliding geom pair, up to its depth."""
        return {}

    @functools.cached_property
    def _names(self) -> tuple[list[int], list[str]]:
        """Each geom's body and each body's name (as the messages give them)."""
        m = self.model
        return m.geom_bodyid.tolist(), [_name(m, b) for b in range(m.nbody)]

    @property
    def _role(self) -> list[int]:
        return self._lists[0]

    @property
    def _tip(self) -> list[bool]:
        return self._lists[1]

    @functools.cached_property
    def _lists(self) -> tuple[list[int], list[bool]]:
        return self.role.tolist(), self.tip.tolist()


class CollisionCheck:
    """``CollisionRules`` as a callable veto for the start-up planner (its own ``MjData``).

    Args:
        model: Compiled world (robot in scene).
        assembly: The assembly in it.
        scene_bodies: The scene's collision bodies (None: every non-robot body but
            ``exclude``).
        exclude: Bodies never counted when no list is given (the task's object).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        assembly: Assembly,
        scene_bodies: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
    ) -> None:
        self.rules = CollisionRules.build(model, assembly, scene_bodies, exclude)
        self.data = mujoco.MjData(model)
        self.last: str = ""

    def verdict(self, q: npt.ArrayLike) -> str:
        """Empty if robot configuration ``q`` is free, else the collision.  # (nq_robot,)"""
        self.last = self.rules.verdict(q, self.data)
        return self.last

    def __call__(self, q: npt.ArrayLike) -> bool:
        """Whether robot configuration ``q`` collides.  # (nq_robot,)"""
        return bool(self.verdict(q))


def _arena_views(data: mujoco.MjData) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Views of every contact's ``dist`` and ``geom`` that fit in ``data``'s arena, or
    ``(None, None)`` where they do not match ``data.contact`` (needs ``ncon >= 1``)."""
    contact = data.contact
    dist, geom = contact.dist, contact.geom  # (ncon,), (ncon, 2): strided over mjContact
    stride = dist.strides[0]
    if stride <= 0 or geom.strides[0] != stride:
        return None, None
    rows = int(data.narena) // stride
    strided = np.lib.stride_tricks.as_strided
    all_dist = strided(dist, shape=(rows,), strides=(stride,), writeable=False)
    all_geom = strided(geom, shape=(rows, 2), strides=geom.strides, writeable=False)
    n = data.ncon
    if not (np.array_equal(all_dist[:n], dist) and np.array_equal(all_geom[:n], geom)):
        return None, None
    return all_dist, all_geom


def scene_body_mask(
    model: mujoco.MjModel,
    robot_body: np.ndarray,
    names: Iterable[str] | None,
    exclude: Iterable[str],
) -> np.ndarray:
    """Which bodies of ``model`` are scene collision bodies (the rule of the module doc).

    Args:
        model: The compiled world.
        robot_body: Which bodies are the robot's.  # (nbody,) bool
        names: The scene's collision bodies (``[scene] collision_bodies``); None: every body
            that is neither the robot's nor in ``exclude`` (nor below one of those).
        exclude: Bodies never counted when ``names`` is None (the task's object).

    Returns:
        Per body, whether it is a scene collision body.  # (nbody,) bool

    Raises:
        BackendError: A name in ``names`` is not a body of ``model``.
    """
    parent = model.body_parentid
    if names is None:
        out = ~robot_body
        out[0] = True
        for name in exclude:
            b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if b > 0:
                out[b] = False
        for b in range(1, model.nbody):  # below an excluded body: excluded too
            if not out[parent[b]] and parent[b] != 0 and not robot_body[b]:
                out[b] = False
        out[robot_body] = False
        return out
    out = np.zeros(model.nbody, dtype=bool)
    out[0] = True  # the world's own geoms: the floor
    for name in names:
        out[_body_id(model, name, "scene collision body")] = True
    for b in range(1, model.nbody):  # bodies below a collision body count as it
        out[b] |= out[parent[b]] and parent[b] != 0 and not robot_body[b]
    out[robot_body] = False
    return out


def _body_id(model: mujoco.MjModel, name: str, what: str) -> int:
    b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if b < 0:
        raise BackendError(f"{what} {name!r} is not a body of the compiled world")
    return int(b)


def _joint_id(model: mujoco.MjModel, name: str) -> int:
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    if j < 0:
        raise BackendError(f"robot joint {name!r} is not a joint of the compiled world")
    return int(j)


def _name(m: mujoco.MjModel, b: int) -> str:
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body {b}"
