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
  that configuration (``q_slide − lower``). The one tolerance for planned and measured
  configurations alike: a run's touch shallower than it is recorded, not failed
  (``flexauto/control/verdict.py`` says why, measured).

A check costs one ``mj_kinematics`` + ``mj_collision`` and a few array look-ups: contacts are
read through views of MuJoCo's contact arrays made once per scratch data
(``flexauto/backends/contact_arrays.py``), never by iterating ``data.contact`` objects (about
180 µs even when empty in mujoco 4.0.1). :meth:`CollisionRules.collides` is the same rule as
a yes/no (what the start-up planner's veto asks), without naming the collision. Where many
configurations are checked, :meth:`CollisionRules.compile` builds the rules on a
collision-only model instead (``flexauto/backends/collision_pairs.py``: no visual geoms, only
the pairs counted here as explicit pairs, no broad phase; after ``NARROW_AFTER`` checks
``mj_collision`` runs on a copy of it whose geoms all sit on the world body,
``narrow_phase_model``): the same verdicts, about a fifth fewer instructions per check on the
IMPROV robots. Synthesis' collision stage checks on it.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import compile_spec
from flexauto.backends.collision_check import CollisionCheck as CollisionCheck
from flexauto.backends.collision_pairs import ROBOT as ROBOT
from flexauto.backends.collision_pairs import SCENE as SCENE
from flexauto.backends.collision_pairs import WELDED as WELDED
from flexauto.backends.collision_pairs import (
    collision_spec,
    counted_pairs_model,
    narrow_phase_model,
)
from flexauto.backends.collision_roles import (
    WorldRoles,
    body_name,
    every_contact_counts,
    pair_rule,
    scene_body_mask,
)
from flexauto.backends.contact_arrays import ContactViews, contact_arrays

__all__ = ["TOUCH_TOLERANCE", "CollisionCheck", "CollisionRules", "scene_body_mask"]

# (who is who in a world, the pair rule and scene_body_mask: flexauto/backends/collision_roles.py;
# the collision-only model: collision_pairs.py; the planner's veto CollisionCheck:
# collision_check.py; CollisionCheck, scene_body_mask, ROBOT, SCENE, WELDED importable here.)

TOUCH_TOLERANCE = 1e-3  # [m]: contacts shallower than this are touching, not colliding

# checks of one CollisionRules after which mj_collision moves to the narrow-phase copy
# (copying a synthesis candidate's model costs about 0.55 ms, a check then about 0.45 us less;
# synthesis' collision stage checks about 80 configurations per IMPROV door survivor, so it
# copies only for the rare candidate with a long collision-free path)
NARROW_AFTER = 1000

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
        return cls(model, *WorldRoles.of(model, assembly, scene_bodies, exclude))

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
        model = counted_pairs_model(spec, dynamic, rules.role, what)
        return cls(model, rules.qpos, rules.role, rules.tip, rules.spring, rules.spring_lower)

    def __getstate__(self) -> dict[str, Any]:
        """The fields alone, for copies and pickles: the caches (the check count, the views
        of scratch datas) are made anew, since a copied data's views would be arrays of
        their own, no longer the data's."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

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
        runs = self._runs  # (inline: a method call would cost what it saves)
        if runs[2] is not data:
            runs[2:] = data, data.qpos
        runs[3][self.qpos] = q  # (numpy converts any array-like; no copy made first)
        _kinematics(self.model, data)
        runs[0] -= 1
        if runs[0] == 0:
            runs[1] = narrow_phase_model(self.model)
        _collision(runs[1], data)
        n = data.ncon
        if n == 0:
            return ""
        views = self._views.get(id(data))  # (inline: the common case costs one look-up)
        if views is None or views[1] is None or views[2] is None:
            dist, geom = contact_arrays(self._views, data)
        else:
            dist, geom = views[1], views[2]
        return self._first(q, dist[:n].tolist(), geom)  # (no min() first: contacts mostly collide)

    def collides(self, q: npt.ArrayLike, data: mujoco.MjData) -> bool:
        """Whether robot configuration ``q`` collides: ``bool(verdict(q, data))`` without
        naming the collision, a yes/no check (as the start-up planner's veto asks). Where
        every contact counts (:attr:`every_contact_counts`), any contact deeper than
        ``TOUCH_TOLERANCE`` answers it without reading its geoms.  # q: (nq_robot,)
        """
        runs = self._runs  # (inline: a method call would cost what it saves)
        if runs[2] is not data:
            runs[2:] = data, data.qpos
        runs[3][self.qpos] = q
        _kinematics(self.model, data)
        runs[0] -= 1
        if runs[0] == 0:
            runs[1] = narrow_phase_model(self.model)
        _collision(runs[1], data)
        n = data.ncon
        if n == 0:
            return False
        views = self._views.get(id(data))
        if views is None or views[1] is None or views[2] is None:
            dist, geom = contact_arrays(self._views, data)
        else:
            dist, geom = views[1], views[2]
        dists = dist[:n].tolist()
        if min(dists) >= -TOUCH_TOLERANCE:
            return False
        return self.every_contact_counts or bool(self._first(q, dists, geom))

    def deepest(self, q: npt.ArrayLike, data: mujoco.MjData) -> tuple[float, str]:
        """The deepest contact at robot configuration ``q`` of a pair the rules count, at
        any depth: how far it penetrates [m] and what touches what (``(0.0, "")`` when no
        counted pair overlaps). The tool tip within its allowance does not count, as in
        :meth:`verdict`, so ``deepest(q)[0] > TOUCH_TOLERANCE`` exactly when ``verdict(q)``
        names a collision. A run asks this of every measured configuration: its soft
        contacts hold a blocked arm about 0.5 mm deep, touching by the planning tolerance.
        # q: (nq_robot,)"""
        data.qpos[self.qpos] = q
        _kinematics(self.model, data)
        _collision(self.collider, data)  # (as it is now: only verdict and collides count)
        n = data.ncon
        if n == 0:
            return 0.0, ""
        dist, geom = contact_arrays(self._views, data)
        dists = dist[:n].tolist()
        if min(dists) >= 0.0:
            return 0.0, ""
        tip_tol = -1.0
        depth, what = 0.0, ""
        for i, dist_i in enumerate(dists):
            if -dist_i <= depth:
                continue
            text, at_tip = self._rule(geom.item(i, 0), geom.item(i, 1))
            if not text:
                continue
            if at_tip:
                if tip_tol < 0:
                    tip_tol = self.tip_tolerance(np.asarray(q, dtype=float))
                if -dist_i <= tip_tol:
                    continue
            depth, what = -dist_i, text
        return depth, what

    def _rule(self, g1: int, g2: int) -> tuple[str, bool]:
        """What a contact between geoms ``g1`` and ``g2`` is (empty: a pair the rules do not
        count) and whether it is the tool tip's, looked up once per pair and remembered."""
        rule = self._pair_rules.get((g1, g2))
        if rule is None:  # (the rules of the module doc: collision_roles.pair_rule)
            rule = self._pair_rules[(g1, g2)] = pair_rule(*self._lists, *self._names, g1, g2)
        return rule

    def _first(self, q: npt.ArrayLike, dists: list[float], geom: np.ndarray) -> str:
        """The first contact of ``dists`` (with geom pairs ``geom``) that is a collision,
        named, or empty."""
        tip_tol = -1.0
        # plain lists: with a handful of contacts a scalar loop beats numpy's per-call cost
        for i, dist_i in enumerate(dists):
            if dist_i >= -TOUCH_TOLERANCE:
                continue
            text, at_tip = self._rule(geom.item(i, 0), geom.item(i, 1))
            if not text:
                continue  # not a pair the rules count
            if at_tip:
                if tip_tol < 0:
                    tip_tol = self.tip_tolerance(np.asarray(q, dtype=float))
                if -dist_i <= tip_tol:
                    continue
            return f"{text} ({-dist_i * 1e3:.1f} mm)"
        return ""

    @functools.cached_property
    def every_contact_counts(self) -> bool:
        """Whether every contact :attr:`model` can report is a collision once deeper than
        ``TOUCH_TOLERANCE``: explicit pairs only (no dynamic collision), each robot against
        robot or a moving robot body against a scene body, none with a sprung tool's tip in
        it (whose allowance depends on the spring's travel) -- as :meth:`compile` builds
        them for a task without a sprung tip."""
        return every_contact_counts(self.model, self.role, self.tip, self.spring >= 0)

    @property
    def collider(self) -> mujoco.MjModel:
        """What the checks run ``mj_collision`` on now (after ``mj_kinematics`` on
        :attr:`model`): :attr:`model`; after ``NARROW_AFTER`` checks, where it collides
        explicit pairs only, its copy that skips the broad phase (``narrow_phase_model``)."""
        return self._runs[1]

    @functools.cached_property
    def _runs(self) -> list[Any]:
        """``[checks left before the narrow-phase copy, collider, the scratch data checked
        last, its qpos]`` (``verdict`` and ``collides`` count down; ``data.qpos`` builds a
        view each read)."""
        return [NARROW_AFTER, self.model, None, None]

    @functools.cached_property
    def _views(self) -> ContactViews:
        """Per scratch ``MjData``: its contact views (``contact_arrays``)."""
        return {}

    @functools.cached_property
    def _pair_rules(self) -> dict[tuple[int, int], tuple[str, bool]]:
        """``_pair_rule`` of each geom pair met so far."""
        return {}

    @functools.cached_property
    def _names(self) -> tuple[list[int], list[str]]:
        """Each geom's body and each body's name (as the messages give them)."""
        m = self.model
        return m.geom_bodyid.tolist(), [body_name(m, b) for b in range(m.nbody)]

    @functools.cached_property
    def _lists(self) -> tuple[list[int], list[bool]]:
        """:attr:`role` and :attr:`tip` as lists (scalar look-ups)."""
        return self.role.tolist(), self.tip.tolist()
