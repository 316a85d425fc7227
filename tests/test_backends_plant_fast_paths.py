"""The MuJoCo plant's fast paths against the straightforward code they replaced (issue 13):
contact classification from the contact arrays vs one loop over ``data.contact[i]``, and the
encoder quantisation with ``np.rint`` on index arrays vs ``np.round`` on the boolean mask."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.assembly.assembly import Assembly
from flexauto.backends import MujocoPlant, PlantOptions, SceneSetup, build_world
from flexauto.backends.base import JointState

SEQ = "base,pb145,link350,pb145,link350,pb115,gripper"


@pytest.fixture(scope="module")
def plant() -> MujocoPlant:
    a = Assembly.from_string(SEQ)
    p = MujocoPlant(build_world(a, SceneSetup.load("pick_place")), a, PlantOptions.realistic())
    for _ in range(50):  # the object settles on its pad: contacts
        p.advance()
    assert p.data.ncon > 0
    return p


def _contacts_plain(p: MujocoPlant) -> tuple[float, int]:
    d, m, f6 = p.data, p.model, np.zeros(6)
    total, collisions = 0.0, 0
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = c.geom1, c.geom2
        r1, r2 = p._robot_geoms[g1], p._robot_geoms[g2]
        if (p._tool_geoms[g1] and not r2) or (p._tool_geoms[g2] and not r1):
            mujoco.mj_contactForce(m, d, i, f6)
            total += float(f6[0])
        elif r1 or r2:
            collisions += 1
    return total, collisions


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_contacts_equal_the_plain_loop_for_any_geom_roles(plant: MujocoPlant, seed: int) -> None:
    rng = np.random.default_rng(seed)
    saved = plant._robot_geoms, plant._tool_geoms, plant._robot_list, plant._tool_list
    try:  # the scene's contacts, classified under random robot / tool roles of the geoms
        robot = rng.random(saved[0].size) < 0.5
        tool = (robot & (rng.random(robot.size) < 0.5)) | (rng.random(robot.size) < 0.2)
        plant._robot_geoms, plant._tool_geoms = robot, tool
        plant._robot_list, plant._tool_list = robot.tolist(), tool.tolist()
        assert plant._contacts() == _contacts_plain(plant)
    finally:
        plant._robot_geoms, plant._tool_geoms, plant._robot_list, plant._tool_list = saved


def test_contacts_with_the_real_roles(plant: MujocoPlant) -> None:
    assert plant._contacts() == _contacts_plain(plant)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-7.0, 7.0), min_size=9, max_size=9))
def test_quantisation_equals_round_on_the_mask(plant: MujocoPlant, q: list[float]) -> None:
    n = len(plant._qadr)
    plant.data.qpos[plant._qadr] = q[:n]
    quant = plant.options.quantization
    plain = plant.data.qpos[plant._qadr].copy()
    r = plant._revolute
    plain[r] = np.round(plain[r] / quant) * quant
    state = MujocoPlant(plant.model, plant.assembly, PlantOptions(), q[:n]).read()
    np.testing.assert_array_equal(state.q, plain)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-7.0, 7.0) | st.sampled_from([-0.0, 0.0, -4e-6, 4e-6]), min_size=9,
                max_size=9), st.sampled_from(["exact", "noisy slice", "noisy index"]))  # fmt: skip
def test_read_is_the_fancy_index_code_bit_for_bit(
    plant: MujocoPlant, q: list[float], path: str
) -> None:
    """``read`` (without position noise: every row scaled at once, the prismatic rows put
    back; with noise: in-place ufuncs on the revolute rows' slice, or the index path) equals
    the code it replaced byte for byte: the sign of a zero rounded from a small negative
    angle too."""
    noise = 0.0 if path == "exact" else 1e-4
    options = PlantOptions(noise_q=noise, seed=7)
    fresh = MujocoPlant(plant.model, plant.assembly, options, q[: len(plant._qadr)])
    if path == "noisy index":  # the path for revolute rows that are not one contiguous run
        fresh._rev_sel = fresh._rev_index
    quant = fresh.options.quantization
    plain = fresh.data.qpos[fresh._qadr]
    if noise:  # the plant drew once when it was built (its delayed reading), then for read()
        rng = np.random.default_rng(7)
        rng.normal(0.0, noise, plain.shape)
        plain += rng.normal(0.0, noise, plain.shape)
    r = fresh._rev_index
    plain[r] = np.rint(plain[r] / quant) * quant
    state = fresh.read()
    assert (fresh._fast_read is not None) == (path == "exact")  # the shipped twin's closure
    assert type(state) is JointState
    assert state.q.tobytes() == plain.tobytes()
    assert state.qd.tobytes() == fresh.data.qvel[fresh._dadr].tobytes()
    true = fresh.true_state()
    assert type(true) is JointState and true.t == state.t == fresh.data.time
    assert true.q.tobytes() == fresh.data.qpos[fresh._qadr].tobytes()


def test_as_slice_only_for_contiguous_runs() -> None:
    from flexauto.backends.mujoco_plant import _as_slice

    assert _as_slice(np.array([2, 3, 4])) == slice(2, 5)
    index = np.array([0, 2, 3])
    assert _as_slice(index) is index
    assert isinstance(_as_slice(np.array([], dtype=int)), np.ndarray)


def test_a_one_tree_world_steps_the_same_without_the_island_search() -> None:
    """The plant turns MuJoCo's constraint islands off for a world of one kinematic tree
    (the robot in a static scene: at most one island, all its dofs), on its own copy of the
    model; the states equal those of the caller's model with islands, bit for bit, through
    joint limits, friction loss and the pen pressing the door. A world with a free object
    (two trees) keeps them."""
    a = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")
    world = build_world(a, SceneSetup.load("door"))
    plant = MujocoPlant(world, a, PlantOptions())
    island = int(mujoco.mjtDisableBit.mjDSBL_ISLAND)
    assert plant.model.opt.disableflags & island and not world.opt.disableflags & island
    d = mujoco.MjData(world)
    d.qpos[:] = plant.data.qpos
    mujoco.mj_forward(world, d)
    rng = np.random.default_rng(2)
    tau = np.array([0.0, 40.0, 25.0, 0.0, 8.0, 0.0])  # towards the door, then pressing
    contacts = 0
    for k in range(600):
        u = tau + rng.normal(0.0, 2.0, 6) if k > 100 else rng.normal(0.0, 5.0, 6)
        plant.apply(np.append(u, 0.0))
        d.ctrl[:] = plant.data.ctrl
        plant.advance()
        mujoco.mj_step(world, d, plant.substeps)
        contacts += plant.data.ncon > 0
        for field in ("qpos", "qvel", "qacc", "qfrc_constraint"):
            assert np.array_equal(getattr(plant.data, field), getattr(d, field)), (k, field)
    assert contacts > 0 and plant.data.nefc > 0
    b = Assembly.from_string(SEQ)
    kept = MujocoPlant(build_world(b, SceneSetup.load("pick_place")), b, PlantOptions())
    assert kept.model.ntree == 2 and not kept.model.opt.disableflags & island


@pytest.mark.parametrize(("scene", "tool"), [("door", "pen"), ("pick_place", "gripper")])
def test_the_world_without_visual_geoms_steps_the_same(scene: str, tool: str) -> None:
    """``run_task``'s plant steps the world compiled without the modules' visual geoms: the
    states, constraint forces, contacts and observations equal those of the full world bit
    for bit, through the pen pressing the door and the gripper's fingers on the cube; a list
    of torques applies as its array does."""
    a = Assembly.from_string(f"base,pb145,link350,pb145,link350,pb115,{tool}")
    world, physics = (build_world(a, SceneSetup.load(scene), visual=v) for v in (True, False))
    assert physics.ngeom < world.ngeom
    full, bare = MujocoPlant(world, a, PlantOptions()), MujocoPlant(physics, a, PlantOptions())
    rng = np.random.default_rng(3)
    tau = np.array([0.0, 40.0, 25.0, 0.0, 8.0, 0.0])  # towards the scene, then pushing
    contacts = 0
    for k in range(600):
        u = tau + rng.normal(0.0, 2.0, 6) if k > 100 else rng.normal(0.0, 5.0, 6)
        u = np.append(u, -np.ones(len(full._qadr) - 6))  # fingers closing (a pen: its slide)
        full.apply(u)
        bare.apply(u.tolist())
        full.advance()
        bare.advance()
        contacts += bare.data.ncon > 0
        for field in ("qpos", "qvel", "qacc", "qfrc_constraint", "efc_force"):
            assert np.array_equal(getattr(full.data, field), getattr(bare.data, field)), k
        assert full.data.ncon == bare.data.ncon
        s, t = full.read(), bare.read()
        assert s.t == t.t and s.q.tobytes() == t.q.tobytes() and s.qd.tobytes() == t.qd.tobytes()
        o, p = full.observe(), bare.observe()
        assert o.keys() == p.keys() and all(np.array_equal(o[key], p[key]) for key in o)
    assert contacts > 0 and bare.data.nefc > 0


def test_the_loop_steps_untimed_the_same_and_leaves_other_clocks_alone() -> None:
    """Inside ``plant.running()`` (the control loop's context) MuJoCo's stage timers stand
    still: every timer's duration stays 0 while the step counts go on, and the states equal
    those of timed steps bit for bit through the pen pressing the door. On leaving, MuJoCo
    times again; a clock someone else installed is neither replaced nor removed."""
    import ctypes

    from flexauto.backends.mujoco_plant import untimed

    a = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")
    world = build_world(a, SceneSetup.load("door"))
    timed, still = MujocoPlant(world, a, PlantOptions()), MujocoPlant(world, a, PlantOptions())
    step = int(mujoco.mjtTimer.mjTIMER_STEP)
    tau = np.array([0.0, 40.0, 25.0, 0.0, 8.0, 0.0, 0.0])  # towards the door, then pressing
    assert mujoco.get_mjcb_time() is None
    contacts = 0
    for _ in range(400):
        timed.apply(tau)
        still.apply(tau)
        timed.advance()
        with still.running():
            assert mujoco.get_mjcb_time() is not None
            still.advance()
        assert mujoco.get_mjcb_time() is None  # timed again after the loop
        contacts += still.data.ncon > 0
        for field in ("qpos", "qvel", "qacc", "qfrc_constraint"):
            assert np.array_equal(getattr(still.data, field), getattr(timed.data, field))
    assert contacts > 0
    assert still.data.timer[step].duration == 0.0 < timed.data.timer[step].duration
    assert still.data.timer[step].number == timed.data.timer[step].number == 400 * 4
    ours = ctypes.CFUNCTYPE(ctypes.c_double)(lambda: 1.0)
    mujoco.set_mjcb_time(ours)
    try:
        with untimed():
            assert mujoco.get_mjcb_time() is ours
        assert mujoco.get_mjcb_time() is ours
    finally:
        mujoco.set_mjcb_time(None)
