"""The collision-only world: only the geoms and the geom pairs the collision rules count.

A world compiled for simulation carries every module's visual meshes (thousands of vertices
each, processed by the compiler) and lets MuJoCo's broad phase find candidate pairs among all
collidable bodies every call, including pairs whose contacts
:class:`~flexauto.backends.collision.CollisionRules` then ignores (scene against scene, the
manipulated object). For a verdict none of that is needed. :func:`collision_spec` turns a
world's spec into one that holds only the collision geoms, and :func:`counted_pairs` lists,
from that spec compiled once, the geom pairs MuJoCo would test dynamically (bitmasks, the
assembler's ``<exclude>`` pairs, MuJoCo's weld and ``filterparent`` filters) and the rules
count (robot against robot, moving robot against a scene collision body). Written back as
explicit ``<pair>`` elements with every geom's ``contype``/``conaffinity`` set to 0
(:func:`pairs_only`; :func:`counted_pairs_model` does both and compiles), the compiled model
leaves the broad and mid phase nothing to find and runs the narrow phase on exactly those
pairs, in the order the dynamic path would (body-pair signature, then geom ids), so contacts,
depths and the first collision named are the same (``tests/test_backends_collision.py``
compares verdicts with the full world's).
:func:`narrow_phase_model` then spares ``mj_collision`` the broad phase's set-up too.

Not for simulation: the contact parameters of explicit pairs are the pair's defaults, not the
geoms' mix, and the scene's own contacts are gone.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from flexauto.assembly.mjcf import compile_spec
from flexauto.errors import BackendError

__all__ = [
    "IGNORED",
    "ROBOT",
    "SCENE",
    "WELDED",
    "collision_spec",
    "counted_pairs",
    "counted_pairs_model",
    "narrow_phase_model",
    "pairs_only",
]

IGNORED, ROBOT, WELDED, SCENE = 0, 1, 2, 3  # geom roles under the collision rules


def collision_spec(spec: mujoco.MjSpec) -> bool:
    """Delete ``spec``'s geoms that collide with nothing (``contype = conaffinity = 0``, the
    visual meshes) and the meshes only they used, and name the unnamed geoms, in place.

    Returns:
        False (``spec`` untouched) when the spec already has explicit pairs (they may name
        any geom), else True.
    """
    if spec.pairs:
        return False
    for geom in list(spec.geoms):
        if geom.contype == 0 and geom.conaffinity == 0:
            spec.delete(geom)
    names = {geom.name for geom in spec.geoms}
    for i, geom in enumerate(spec.geoms):  # explicit pairs name their geoms
        if not geom.name:
            geom.name = next(
                n for k in range(i, i + len(names) + 1) if (n := f"_geom{k}") not in names
            )
            names.add(geom.name)
    used = {geom.meshname for geom in spec.geoms}
    for mesh in list(spec.meshes):
        if mesh.name not in used:
            spec.delete(mesh)
    return True


def counted_pairs(model: mujoco.MjModel, role: np.ndarray) -> list[tuple[int, int]]:
    """Geom pairs MuJoCo's dynamic collision tests in ``model`` and the rules count.

    Args:
        model: A compiled world without explicit pairs.
        role: Each geom's role (``IGNORED``, ``ROBOT``, ``WELDED``, ``SCENE``).
            # (ngeom,)

    Returns:
        ``(g1, g2)`` with ``g1``'s body before ``g2``'s, ordered by body pair, then geom ids.
    """
    ct, ca = model.geom_contype, model.geom_conaffinity
    body, weld, parent = model.geom_bodyid, model.body_weldid, model.body_parentid
    excluded = {int(s) & 0xFFFFFFFF for s in model.exclude_signature}
    robot = (role == ROBOT) | (role == WELDED)
    live = np.flatnonzero((ct != 0) | (ca != 0))
    out = []
    for i, g1 in enumerate(live):
        for g2 in live[i + 1 :]:
            b1, b2 = int(body[g1]), int(body[g2])
            if b1 == b2 or not (ct[g1] & ca[g2] or ct[g2] & ca[g1]):
                continue
            counted = (robot[g1] and robot[g2]) or (
                {int(role[g1]), int(role[g2])} == {ROBOT, SCENE}  # moving robot, scene body
            )
            if not counted or ((min(b1, b2) << 16) + max(b1, b2)) in excluded:
                continue
            w1, w2 = int(weld[b1]), int(weld[b2])
            p1, p2 = int(weld[parent[w1]]), int(weld[parent[w2]])
            if w1 == w2 or (w1 != 0 and w2 != 0 and (w1 == p2 or w2 == p1)):
                continue
            out.append((int(g1), int(g2)) if b1 < b2 else (int(g2), int(g1)))
    out.sort(key=lambda p: ((int(body[p[0]]) << 16) + int(body[p[1]]), p))
    return out


def pairs_only(spec: mujoco.MjSpec, model: mujoco.MjModel, pairs: list[tuple[int, int]]) -> None:
    """Make ``spec`` (the one ``model`` was compiled from) test exactly ``pairs``: every
    geom's bitmasks set to 0, one explicit ``<pair>`` per entry, with the geoms' larger margin
    and gap (as the dynamic path takes them)."""
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = 0, 0
    for g1, g2 in pairs:
        pair = spec.add_pair()
        pair.geomname1, pair.geomname2 = model.geom(g1).name, model.geom(g2).name
        pair.margin = float(max(model.geom_margin[g1], model.geom_margin[g2]))
        pair.gap = float(max(model.geom_gap[g1], model.geom_gap[g2]))


def counted_pairs_model(
    spec: mujoco.MjSpec, dynamic: mujoco.MjModel, role: np.ndarray, what: str
) -> mujoco.MjModel:
    """``spec`` (consumed) compiled again to test exactly the pairs the rules count
    (:func:`counted_pairs` of ``dynamic``, written by :func:`pairs_only`).

    Args:
        spec: A spec :func:`collision_spec` kept, that ``dynamic`` was compiled from.
        dynamic: ``spec`` compiled as it was (dynamic collision).
        role: Each geom's role in ``dynamic``.  # (ngeom,)
        what: What the spec is, for the compiler's error message.

    Raises:
        ModelError: MuJoCo rejected the model.
        BackendError: The compiled model's geoms or qpos addresses are not ``dynamic``'s.
    """
    pairs_only(spec, dynamic, counted_pairs(dynamic, role))
    model = compile_spec(spec, what)
    if model.ngeom != dynamic.ngeom or not np.array_equal(
        model.jnt_qposadr, dynamic.jnt_qposadr
    ):  # SHOULD NOT OCCUR: the same spec, only pairs added
        raise BackendError(
            f"{what}: the collision-only model has {model.ngeom} geoms and qpos addresses "
            f"{model.jnt_qposadr.tolist()}, the compiled world {dynamic.ngeom} and "
            f"{dynamic.jnt_qposadr.tolist()} (adding pairs must keep both)"
        )
    return model


def narrow_phase_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """The model to run ``mj_collision`` with on data whose kinematics ran on ``model``: where
    ``model`` collides explicit pairs only, a copy of it with every geom on the world body;
    else ``model`` itself.

    With no geom that collides dynamically (every ``contype`` and ``conaffinity`` 0, no
    flex), MuJoCo's broad phase finds no pair, but only after it has computed the principal
    axes of the geoms' positions (a 3x3 eigen-decomposition: about 0.4 us of a 3 us check on
    the IMPROV robots); it returns before that when no geom is on a moving body. The narrow
    phase of explicit pairs reads the geoms' poses from the data, not their bodies (only the
    sleep filter reads ``geom_bodyid``, so sleeping must be off), so the copy reports the same
    contacts (``tests/test_backends_collision.py`` compares every field of them). It has the
    same sizes as ``model``, so the scratch data made from ``model`` serves it. Not for
    kinematics: its geoms would follow the world.
    """
    sleep = model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP
    if model.geom_contype.any() or model.geom_conaffinity.any() or model.nflex or sleep:
        return model
    out = copy.copy(model)  # (mj_copyModel: its own arrays)
    out.geom_bodyid[:] = 0
    return out
