"""The one collision rule set against a straightforward reference implementation."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import mujoco
import numpy as np
import pytest

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.backends.collision import TOUCH_TOLERANCE, CollisionCheck, CollisionRules
from flexauto.backends.scene import SceneSetup, build_world
from flexauto.errors import BackendError

WORLDS = {
    "door": "base,pb145,link350,pb145,link350,pb115,pen",
    "pick_place": "base,pb145,link350,pb145,link350,pb115,gripper",
}


class _Roles(NamedTuple):
    """Who is who in a contact, as the rules of flexauto.backends.collision see it."""

    robot: set[int]  # the assembly's bodies
    is_scene: Callable[[int], bool]  # a body of the world or under a listed collision body
    tip_body: int  # the body of the tcp site
    travel: float  # [m] the tip's allowance: its spring's compression, at least the tolerance


def _roles(m: mujoco.MjModel, assembly: Assembly, listed: list[str], q: np.ndarray) -> _Roles:
    robot = {
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, assembly.prefix(k) + b.name)
        for k, mod in enumerate(assembly.modules)
        for b in mod.bodies
    }
    roots = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in listed}

    def is_scene(b: int) -> bool:
        if b == 0:
            return True  # the world's own geoms (the floor)
        while b != 0:
            if b in robot:
                return False
            if b in roots:
                return True
            b = int(m.body_parentid[b])
        return False

    tip_body = int(m.site_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")])
    travel = TOUCH_TOLERANCE
    for i, info in enumerate(assembly.joints):
        if info.joint.passive and info.joint.kind == "prismatic" and info.on_tcp_chain:
            travel = max(float(q[i]) - info.joint.lower, TOUCH_TOLERANCE)
    return _Roles(robot, is_scene, tip_body, travel)


def _reference(
    m: mujoco.MjModel, d: mujoco.MjData, assembly: Assembly, listed: list[str], q: np.ndarray
) -> str:
    """The rules of flexauto.backends.collision, written out contact by contact."""
    robot, is_scene, tip_body, travel = _roles(m, assembly, listed, q)
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        depth = -float(c.dist)
        name1, name2 = m.body(b1).name, m.body(b2).name
        if b1 in robot and b2 in robot:
            if depth > TOUCH_TOLERANCE:
                return f"self-collision between {name1} and {name2} ({depth * 1e3:.1f} mm)"
            continue
        for r, o, rn, on in ((b1, b2, name1, name2), (b2, b1, name2, name1)):
            if r in robot and is_scene(o) and m.body_weldid[r] != 0:
                tol = travel if r == tip_body else TOUCH_TOLERANCE
                if depth > tol:
                    return f"{rn} hits scene body {on} ({depth * 1e3:.1f} mm)"
    return ""


def _verdicts_equal_the_reference(
    rules: CollisionRules, full: mujoco.MjModel, assembly: Assembly, listed: list[str], seed: int
) -> dict[str, int]:
    """Asserts ``rules``' verdict equals :func:`_reference` on the ``full`` world at 1000
    random configurations (tool joints drawn too); returns how many of each kind it saw."""
    arm = ArmModel.from_assembly(assembly)
    rng = np.random.default_rng(seed)
    qs = arm.full_path(rng.uniform(arm.arm_lower, arm.arm_upper, size=(1000, arm.n)))
    tool = [*arm.passive, *arm.grippers]
    if tool:
        qs[:, tool] = rng.uniform(arm.lower[tool], arm.upper[tool], size=(1000, len(tool)))
    d1, d2 = mujoco.MjData(rules.model), mujoco.MjData(full)
    kinds = {"free": 0, "self": 0, "scene": 0}
    for q in qs:
        got = rules.verdict(q, d1)
        d2.qpos[rules.qpos] = q
        mujoco.mj_kinematics(full, d2)
        mujoco.mj_collision(full, d2)
        assert got == _reference(full, d2, assembly, listed, q), q
        kinds["free" if not got else "self" if got.startswith("self") else "scene"] += 1
    return kinds


@pytest.mark.parametrize("scene_name", sorted(WORLDS))
def test_verdicts_equal_the_reference_on_1000_configurations(scene_name: str) -> None:
    assembly = Assembly.from_string(WORLDS[scene_name])
    scene = SceneSetup.load(scene_name)
    world = build_world(assembly, scene, scene.frames)
    listed = list(scene.raw["scene"]["collision_bodies"])
    rules = CollisionRules.build(world, assembly, listed)
    kinds = _verdicts_equal_the_reference(rules, world, assembly, listed, seed=11)
    assert min(kinds.values()) >= 20, kinds  # every kind of verdict is exercised


def test_the_pen_tip_may_press_as_deep_as_its_spring_travels() -> None:
    assembly = Assembly.from_string(WORLDS["door"])
    scene = SceneSetup.load("door")
    world = build_world(assembly, scene, scene.frames)
    rules = CollisionRules.build(world, assembly, ["door", "door_stand"])
    slide = assembly.joints[-1].joint
    q = np.zeros(len(assembly.joints))
    q[-1] = slide.upper
    assert rules.tip_tolerance(q) == pytest.approx(slide.upper - slide.lower)
    q[-1] = slide.lower
    assert rules.tip_tolerance(q) == TOUCH_TOLERANCE


def test_check_is_the_rules_as_a_callable_and_unknown_bodies_are_named() -> None:
    assembly = Assembly.from_string(WORLDS["door"])
    world = build_world(assembly, SceneSetup.load("door"))
    check = CollisionCheck(world, assembly, ["door", "door_stand"])
    assert not check(np.zeros(7)) and check.verdict(np.zeros(7)) == check.last == ""
    folded = np.array([0.813, -1.366, -2.724, -2.869, 1.859, 2.449, -0.01])
    assert check(folded) and check.last == ""  # a yes/no: verdict() names it
    assert check.verdict(folded).startswith("self-collision between m2_link and m4_link")
    assert check.last.startswith("self-collision between m2_link and m4_link")
    with pytest.raises(BackendError, match="'wall'"):
        CollisionRules.build(world, assembly, ["wall"])


def _improv_world(improv_db, sequence: str):  # type: ignore[no-untyped-def]
    from flexauto.modules.library import ModuleLibrary

    assembly = Assembly.from_string(sequence, ModuleLibrary.load(improv_db, repair=True))
    return assembly, SceneSetup.load(None), []


def _world(world: str, request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    """A shipped scene's robot in its scene (``door``, ``pick_place``) or an IMPROV robot
    alone: ``(assembly, scene, collision bodies, frames, the world as assembled)``."""
    if world in WORLDS:
        assembly, scene = Assembly.from_string(WORLDS[world]), SceneSetup.load(world)
        listed = list(scene.raw["scene"]["collision_bodies"])
    else:  # an IMPROV robot alone (the timor comparison of bench_collision)
        assembly, scene, listed = _improv_world(request.getfixturevalue("improv_db"), world)
    frames = scene.frames if scene.xml is not None else None
    return assembly, scene, listed, frames, build_world(assembly, scene, frames)


@pytest.mark.parametrize(
    "world", ["door", "pick_place", "1,21,14,22,6,23,15,101", "1,21,4,21,5,23,7,12"]
)
def test_the_collision_only_model_gives_the_reference_verdicts_on_1000_configurations(
    world: str, request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``CollisionRules.compile`` (visual geoms dropped, only the counted pairs, as explicit
    pairs) against the reference on the full world: the same verdict string every time,
    before and after the check moves to the narrow-phase copy (here after 500 checks)."""
    import flexauto.backends.collision as collision
    from flexauto.backends.scene import world_spec

    monkeypatch.setattr(collision, "NARROW_AFTER", 500)
    assembly, scene, listed, frames, full = _world(world, request)
    rules = CollisionRules.compile(world_spec(assembly, scene, frames), assembly, listed)
    m = rules.model
    assert m.ngeom < full.ngeom and m.npair > 0  # the visual geoms are gone, pairs explicit
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert rules.collider is m
    kinds = _verdicts_equal_the_reference(rules, full, assembly, listed, seed=12)
    assert rules.collider is not m and not rules.collider.geom_bodyid.any()  # moved
    if not listed:
        del kinds["scene"]  # a robot alone: nothing to hit
    assert min(kinds.values()) >= 20, kinds


def test_a_spec_with_explicit_pairs_of_its_own_is_compiled_whole() -> None:
    from flexauto.backends.scene import world_spec

    assembly = Assembly.from_string(WORLDS["door"])
    scene = SceneSetup.load("door")
    spec = world_spec(assembly, scene, scene.frames)
    geoms = [g for g in spec.geoms if g.contype or g.conaffinity]
    pair = spec.add_pair()
    pair.geomname1, pair.geomname2 = geoms[0].name, geoms[-1].name
    rules = CollisionRules.compile(spec, assembly, ["door", "door_stand"])
    full = build_world(assembly, scene, scene.frames)
    assert rules.model.ngeom == full.ngeom and rules.model.npair == 1
    assert rules.model.geom_contype.any()  # the dynamic collision as compiled


@pytest.mark.parametrize("world", ["door", "1,21,4,21,5,23,7,12"])
def test_the_collision_only_model_has_every_counted_contact_of_the_full_world(
    world: str, request: pytest.FixtureRequest
) -> None:
    """Not only the first collision: every contact between a pair the rules count (robot and
    robot, moving robot and scene body), at any depth, is in the collision-only model with
    the same distance, and it has no other contact."""
    from flexauto.backends.collision import ROBOT, SCENE, WELDED
    from flexauto.backends.scene import world_spec

    assembly, scene, listed, frames, full = _world(world, request)
    rules = CollisionRules.build(full, assembly, listed)
    only = CollisionRules.compile(world_spec(assembly, scene, frames, False), assembly, listed)
    robot = {ROBOT, WELDED}

    def counted(g1: int, g2: int) -> bool:
        r = {int(rules.role[g1]), int(rules.role[g2])}
        return r <= robot or r == {ROBOT, SCENE}

    def contacts(m: mujoco.MjModel, d: mujoco.MjData, keep: bool) -> list[tuple]:
        out = []
        for (g1, g2), dist in zip(d.contact.geom.tolist(), d.contact.dist.tolist(), strict=True):
            if not keep or counted(g1, g2):
                out.append((m.geom(g1).name, m.geom(g2).name, round(dist, 12)))
        return out

    arm = ArmModel.from_assembly(assembly)
    qs = arm.full_path(np.random.default_rng(4).uniform(arm.arm_lower, arm.arm_upper, (300, arm.n)))
    d1, d2 = mujoco.MjData(full), mujoco.MjData(only.model)
    seen = 0
    for q in qs:
        for m, d in ((full, d1), (only.model, d2)):
            d.qpos[rules.qpos] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
        want = contacts(full, d1, keep=True)
        assert contacts(only.model, d2, keep=False) == want, q
        seen += len(want)
    assert seen > 100  # contacts were compared, not only empty lists


@pytest.mark.parametrize("world", ["door", "1,21,14,22,6,23,15,101"])
def test_the_narrow_phase_model_reports_the_contacts_of_the_model(
    world: str, request: pytest.FixtureRequest
) -> None:
    """``mj_collision`` on ``narrow_phase_model`` of a collision-only model (every geom on
    the world body: no broad phase set-up), with the kinematics of the model, gives every
    contact field of ``mj_collision`` on the model itself; a world that collides dynamically
    is its own narrow phase model (its broad phase finds the pairs)."""
    from flexauto.backends.collision_pairs import narrow_phase_model
    from flexauto.backends.scene import world_spec

    assembly, scene, listed, frames, full = _world(world, request)
    assert narrow_phase_model(full) is full
    rules = CollisionRules.compile(world_spec(assembly, scene, frames, False), assembly, listed)
    m = rules.model
    narrow = narrow_phase_model(m)
    assert narrow is not m and not narrow.geom_bodyid.any() and m.geom_bodyid.any()
    arm = ArmModel.from_assembly(assembly)
    qs = arm.full_path(np.random.default_rng(6).uniform(arm.arm_lower, arm.arm_upper, (500, arm.n)))
    d = mujoco.MjData(m)
    fields = [f for f in dir(d.contact) if not f.startswith("_")]  # every field MuJoCo has
    assert {"dist", "pos", "frame", "geom"} <= set(fields)
    seen = 0
    for q in qs:
        d.qpos[rules.qpos] = q
        mujoco.mj_kinematics(m, d)
        got = []
        for model in (m, narrow):
            mujoco.mj_collision(model, d)
            got.append([np.array(getattr(d.contact, f)) for f in fields])
        for field, a, b in zip(fields, *got, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"{field} at {q}")
        seen += d.ncon
    assert seen > 200  # contacts were compared, not only empty arrays


def test_contacts_read_through_the_arena_views_equal_the_contact_fields(
    improv_db, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """The verdict reads contacts through strided views of each scratch data's arena, made
    once per data: the same verdicts as reading ``data.contact`` every call (the fallback
    where the views do not match), with two scratch datas of one model used in turn."""
    import flexauto.backends.contact_arrays as contact_arrays
    from flexauto.backends.scene import world_spec

    assembly, scene, _ = _improv_world(improv_db, "1,21,4,21,5,23,7,12")
    views = CollisionRules.compile(world_spec(assembly, scene, visual=False), assembly)
    plain = CollisionRules.compile(world_spec(assembly, scene, visual=False), assembly)
    arm = ArmModel.from_assembly(assembly)
    qs = arm.full_path(np.random.default_rng(5).uniform(arm.arm_lower, arm.arm_upper, (300, arm.n)))
    datas = [mujoco.MjData(views.model), mujoco.MjData(views.model)]
    got = [views.verdict(q, datas[k % 2]) for k, q in enumerate(qs)]
    monkeypatch.setattr(contact_arrays, "arena_views", lambda data: (None, None))
    d_plain = mujoco.MjData(plain.model)
    want = [plain.verdict(q, d_plain) for q in qs]
    assert got == want
    assert sum(map(bool, want)) > 30  # colliding configurations were compared
    assert all(views._views[id(d)][1] is not None for d in datas)  # read through the views
    assert plain._views[id(d_plain)][1] is None  # read field by field


def test_rules_copied_or_pickled_with_their_data_after_use_keep_their_verdicts(
    improv_db,
) -> None:  # type: ignore[no-untyped-def]
    """A rule set that has checked (past the narrow-phase copy, its views made) copied or
    pickled together with its scratch data: the copy's verdicts on the copied data are the
    original's (its caches are made anew, not carried as arrays detached from the data)."""
    import copy
    import pickle

    from flexauto.backends.collision import NARROW_AFTER
    from flexauto.backends.scene import world_spec

    assembly, scene, _ = _improv_world(improv_db, "1,21,14,22,6,23,15,101")
    rules = CollisionRules.compile(world_spec(assembly, scene, visual=False), assembly)
    arm = ArmModel.from_assembly(assembly)
    qs = arm.full_path(np.random.default_rng(7).uniform(arm.arm_lower, arm.arm_upper, (300, arm.n)))
    data = mujoco.MjData(rules.model)
    for _ in range(NARROW_AFTER // len(qs) + 1):
        want = [rules.verdict(q, data) for q in qs]
    assert rules.collider is not rules.model and sum(map(bool, want)) > 30
    for r, d in (pickle.loads(pickle.dumps((rules, data))), copy.deepcopy((rules, data))):
        assert [r.verdict(q, d) for q in qs] == want
        assert [r.collides(q, d) for q in qs] == [bool(w) for w in want]


@pytest.mark.parametrize(
    "world", ["door", "pick_place", "1,21,14,22,6,23,15,101", "1,21,4,21,5,23,7,12"]
)
def test_the_yes_no_check_is_the_verdict_as_a_bool_on_1000_configurations(
    world: str, request: pytest.FixtureRequest
) -> None:
    """``collides`` answers ``bool(verdict)`` on the collision-only model (where every
    contact counts, or the pen tip's allowance needs the geoms) and on the world as
    assembled (dynamic collision: the contacts' roles decide)."""
    from flexauto.backends.scene import world_spec

    assembly, scene, listed, frames, full = _world(world, request)
    only = CollisionRules.compile(world_spec(assembly, scene, frames, False), assembly, listed)
    whole = CollisionRules.build(full, assembly, listed)
    assert only.every_contact_counts == (world != "door")  # the pen tip presses the door
    assert not whole.every_contact_counts
    arm = ArmModel.from_assembly(assembly)
    rng = np.random.default_rng(13)
    qs = arm.full_path(rng.uniform(arm.arm_lower, arm.arm_upper, size=(1000, arm.n)))
    tool = [*arm.passive, *arm.grippers]
    if tool:
        qs[:, tool] = rng.uniform(arm.lower[tool], arm.upper[tool], size=(1000, len(tool)))
    hits = 0
    for rules in (only, whole):
        d = mujoco.MjData(rules.model)
        for q in qs:
            yes = rules.collides(q, d)
            assert yes == bool(rules.verdict(q, d)), q
            hits += yes
    assert 100 < hits < 2 * len(qs) - 100  # both answers were given


def _reference_deepest(
    m: mujoco.MjModel, d: mujoco.MjData, assembly: Assembly, listed: list[str], q: np.ndarray
) -> float:
    """The deepest contact the rules count, at any depth, written out contact by contact
    (the tip within its spring's travel does not count)."""
    robot, is_scene, tip_body, travel = _roles(m, assembly, listed, q)
    deepest = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        depth = -float(c.dist)
        if b1 in robot and b2 in robot:
            deepest = max(deepest, depth)
            continue
        for r, o in ((b1, b2), (b2, b1)):
            counted = r in robot and is_scene(o) and m.body_weldid[r] != 0
            if counted and (r != tip_body or depth > travel):
                deepest = max(deepest, depth)
    return deepest


@pytest.mark.parametrize("scene_name", sorted(WORLDS))
def test_the_deepest_touch_is_the_rules_at_any_depth(scene_name: str) -> None:
    """``deepest``: the rules' pairs at any depth (what a run judges on every measured
    configuration), deeper than ``TOUCH_TOLERANCE`` exactly where ``verdict`` names a
    collision; shallow touches (0 to 1 mm), which the verdict calls free, are found too."""
    assembly = Assembly.from_string(WORLDS[scene_name])
    scene = SceneSetup.load(scene_name)
    world = build_world(assembly, scene, scene.frames)
    listed = list(scene.raw["scene"]["collision_bodies"])
    check = CollisionCheck(world, assembly, listed)
    arm = ArmModel.from_assembly(assembly)
    rng = np.random.default_rng(17)
    qs = arm.full_path(rng.uniform(arm.arm_lower, arm.arm_upper, size=(400, arm.n)))
    tool = [*arm.passive, *arm.grippers]
    qs[:, tool] = rng.uniform(arm.lower[tool], arm.upper[tool], size=(400, len(tool)))
    d = mujoco.MjData(world)
    hits = []
    for q in qs:
        depth, what = check.deepest(q)
        d.qpos[check.rules.qpos] = q
        mujoco.mj_kinematics(world, d)
        mujoco.mj_collision(world, d)
        assert depth == _reference_deepest(world, d, assembly, listed, q), q
        assert (depth > TOUCH_TOLERANCE) == bool(check.verdict(q)), q
        assert bool(what) == (depth > 0.0), (depth, what)
        if depth > TOUCH_TOLERANCE:
            hits.append(q)
    assert len(hits) > 40  # deep ones were met
    # shallow: bisect from the zero configuration (free) towards a colliding one until the
    # deepest touch lies between 0 and TOUCH_TOLERANCE: the verdict says free, deepest not
    free = arm.full_path(np.zeros((1, arm.n)))[0]
    assert check.deepest(free) == (0.0, "")
    shallow = 0
    for q_hit in hits[:10]:
        lo, hi = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            depth, what = check.deepest(free + mid * (q_hit - free))
            if 0.0 < depth <= TOUCH_TOLERANCE:
                assert not check.verdict(free + mid * (q_hit - free)) and what, (depth, what)
                shallow += 1
                break
            lo, hi = (mid, hi) if depth == 0.0 else (lo, mid)
    assert shallow >= 5, shallow
