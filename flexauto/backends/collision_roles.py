"""Who is who in a world, for the collision rules: each geom's role and how a contact counts.

:class:`~flexauto.backends.collision.CollisionRules` judges contacts by the bodies they join.
:class:`WorldRoles` reads, from the compiled world and the assembly, each geom's role
(``IGNORED``, a moving ``ROBOT`` body, a robot body ``WELDED`` to the world, a ``SCENE``
collision body: :func:`scene_body_mask`), which geoms are the tool's tip (the body of the
``tcp`` site), the tool's spring slide and the robot joints' qpos addresses.
:func:`pair_rule` says how a contact between two geoms counts (robot against robot:
self-collision; a moving robot body against a scene body: collision, with the tip's allowance
where the tip is in it; anything else: never), :func:`every_contact_counts` whether a model
can report only contacts that count.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.backends.collision_pairs import IGNORED, ROBOT, SCENE, WELDED
from flexauto.errors import BackendError

__all__ = ["WorldRoles", "body_name", "every_contact_counts", "pair_rule", "scene_body_mask"]


class WorldRoles(NamedTuple):
    """The robot's joints and every geom's part under the collision rules in one world: the
    fields of :class:`~flexauto.backends.collision.CollisionRules` after its ``model``, in its
    order (its attributes say what each is, with shapes and units)."""

    qpos: np.ndarray
    role: np.ndarray
    tip: np.ndarray
    spring: int
    spring_lower: float

    @classmethod
    def of(
        cls,
        model: mujoco.MjModel,
        assembly: Assembly,
        scene_bodies: Iterable[str] | None = None,
        exclude: Iterable[str] = (),
    ) -> WorldRoles:
        """The roles in the compiled ``model`` holding ``assembly``'s bodies and joints
        (``m<k>_...``); ``scene_bodies`` and ``exclude`` as for :func:`scene_body_mask`.

        Raises:
            BackendError: A named body or a robot joint is not in the model.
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
        return cls(qpos, role, tip, spring, lower)


def pair_rule(
    role: list[int], tip: list[bool], body: list[int], name: list[str], g1: int, g2: int
) -> tuple[str, bool]:
    """How a contact between geoms ``g1`` and ``g2`` counts (the rules of
    :mod:`flexauto.backends.collision`): its message up to the depth (empty: never a
    collision) and whether the tool tip's allowance applies to it.

    Args:
        role: Each geom's role (:attr:`WorldRoles.role` as a list).
        tip: Whether each geom is the tool tip's (:attr:`WorldRoles.tip` as a list).
        body: Each geom's body.
        name: Each body's name, as the messages give it.
        g1: One geom of the contact.
        g2: The other.
    """
    r1, r2 = role[g1], role[g2]
    n1, n2 = name[body[g1]], name[body[g2]]
    if r1 != SCENE and r2 != SCENE:
        if r1 != IGNORED and r2 != IGNORED:
            return f"self-collision between {n1} and {n2}", False
        return "", False
    if r1 == ROBOT or r2 == ROBOT:  # the other is a scene body
        robot, other = (n1, n2) if r1 == ROBOT else (n2, n1)
        return f"{robot} hits scene body {other}", tip[g1] or tip[g2]
    return "", False


def every_contact_counts(
    model: mujoco.MjModel, role: np.ndarray, tip: np.ndarray, sprung: bool
) -> bool:
    """Whether every contact ``model`` can report is a collision once deeper than the touch
    tolerance: explicit pairs only (no dynamic collision), each robot against robot or a moving
    robot body against a scene body, none with a ``sprung`` tool's tip in it (whose allowance
    depends on the spring's travel).

    Args:
        model: The compiled model the contacts come from.
        role: Each geom's role.  # (ngeom,)
        tip: Whether each geom is the tool tip's.  # (ngeom,)
        sprung: Whether the tool has a spring slide (a rigid tip has no allowance).
    """
    if model.geom_contype.any() or model.geom_conaffinity.any():
        return False
    robot = {ROBOT, WELDED}
    for g1, g2 in zip(model.pair_geom1.tolist(), model.pair_geom2.tolist(), strict=True):
        roles = {int(role[g1]), int(role[g2])}
        at_tip = sprung and bool(tip[g1] or tip[g2])
        if not (roles <= robot or (roles == {ROBOT, SCENE} and not at_tip)):
            return False
    return True


def scene_body_mask(
    model: mujoco.MjModel,
    robot_body: np.ndarray,
    names: Iterable[str] | None,
    exclude: Iterable[str],
) -> np.ndarray:
    """Which bodies of ``model`` are scene collision bodies (the rule of
    :mod:`flexauto.backends.collision`).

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


def body_name(m: mujoco.MjModel, b: int) -> str:
    """Body ``b``'s name as the collision messages give it (``body 3`` when unnamed)."""
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or f"body {b}"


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
