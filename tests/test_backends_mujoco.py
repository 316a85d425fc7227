"""The MuJoCo plant: zero-order hold, encoder quantisation, delay, pulses, contact planning."""

from __future__ import annotations

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import (
    ENCODER_RESOLUTION,
    ForcePulse,
    MujocoPlant,
    Plant,
    PlantOptions,
    SceneSetup,
    build_world,
    find_scene,
    plan_contact,
    press_depth,
)
from flexauto.backends.collision import CollisionCheck
from flexauto.errors import BackendError

SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


@pytest.fixture(scope="module")
def assembly() -> Assembly:
    return Assembly.from_string(SEQ)


def test_plant_is_abstract() -> None:
    with pytest.raises(TypeError):
        Plant()  # type: ignore[abstract]


def test_zero_order_hold_at_500_hz(assembly: Assembly) -> None:
    plant = MujocoPlant(build_world(assembly, SceneSetup.load(None)), assembly, PlantOptions())
    assert plant.substeps == 4 and plant.model.opt.timestep == 0.0005
    tau = np.array([1.0, -2.0, 3.0, 0.5, 0.25, -0.5, 99.0])  # the passive slide is ignored
    plant.apply(tau)
    t0 = plant.time
    plant.advance()
    assert plant.time == pytest.approx(t0 + 0.002)
    np.testing.assert_allclose(plant.data.ctrl, tau[:6])  # held over the 4 physics steps
    plant.close()


def test_encoder_quantisation_and_one_period_delay(assembly: Assembly) -> None:
    model = build_world(assembly, SceneSetup.load(None))
    plant = MujocoPlant(model, assembly, PlantOptions(delay=1), q0=[0.1234567] * 6 + [0.0])
    res = ENCODER_RESOLUTION
    assert res == pytest.approx(np.deg2rad(0.001))
    first = plant.read()
    np.testing.assert_allclose(first.q[:6] / res, np.round(first.q[:6] / res), atol=1e-9)
    assert abs(first.q[0] - 0.1234567) <= res / 2
    plant.advance()  # gravity pulls the arm: the true state moves, the reading lags one period
    moved = plant.true_state()
    delayed = plant.read()
    assert delayed.t == pytest.approx(first.t)
    np.testing.assert_allclose(delayed.q, first.q)
    assert np.abs(moved.q - first.q).max() > 0
    plant.advance()
    assert plant.read().t == pytest.approx(moved.t)


def test_force_pulse_window_and_parse(assembly: Assembly) -> None:
    p = ForcePulse.parse("pulse:20@4.0:0.1:-y")
    np.testing.assert_allclose(p.force, [0, -20, 0])
    assert not p.force_at(3.999).any() and p.force_at(4.05)[1] == -20.0
    assert not p.force_at(4.1).any()
    assert ForcePulse.parse("5@1").duration == 0.1
    with pytest.raises(BackendError, match="F@T"):
        ForcePulse.parse("twenty@now")
    plant = MujocoPlant(
        build_world(assembly, SceneSetup.load(None)), assembly, PlantOptions(pulses=(p,))
    )
    plant.task_start = 0.0
    while plant.time < 4.0:
        plant.advance()
    plant.advance()
    np.testing.assert_allclose(plant.external_force(), [0, -20, 0])


def test_pen_press_depth_from_the_spring(assembly: Assembly) -> None:
    # 1000 N/m, relaxed at +10 mm, stop at 0: 10 N preload, 20 N needs 10 mm more
    assert press_depth(assembly, 20.0) == pytest.approx(0.01)
    with pytest.raises(BackendError, match="compression"):
        press_depth(assembly, 45.0)
    grip = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,gripper")
    assert press_depth(grip, 20.0) == 0.0


def test_contact_plan_offsets_only_where_the_path_touches(assembly: Assembly) -> None:
    gt = np.load(find_scene("door") / "ground_truth.npz")
    model = build_world(assembly, SceneSetup.load("door"))
    plan = plan_contact(model, gt["position"], gt["quaternion"], 0.01)
    touching = plan.distance <= 5e-4  # on the (faceted) surface
    assert touching.mean() > 0.5
    assert np.all(plan.weight[touching] == 1.0)
    hit = np.isfinite(plan.distance)
    np.testing.assert_allclose(
        plan.offset[hit], plan.weight[hit] * (plan.distance[hit] + 0.01), atol=1e-12
    )
    assert np.all(plan.weight[plan.distance > 0.01] == 0.0)
    assert np.all(plan.offset[plan.distance > 0.01] == 0.0)
    # the depth the ranked reference presses with: the plan's in full contact; ramped in
    # over twice the window, the distance counting up to ``touch`` only
    depth, ramp = plan.pressed()
    full = plan.weight == 1.0
    np.testing.assert_array_equal(ramp[full], 1.0)
    np.testing.assert_array_equal(depth[full], plan.offset[full])
    fade = hit & ~full
    assert np.all(ramp[fade] >= plan.weight[fade]) and np.all(ramp[fade] < 1.0)
    assert np.any((plan.weight == 0.0) & (ramp > 0.0))  # starts before the contact weight
    assert np.all(ramp[plan.distance >= 0.02] == 0.0) and np.all(ramp[~hit] == 0.0)
    np.testing.assert_allclose(depth[fade], ramp[fade] * (plan.touch + 0.01), atol=1e-15)
    same, w = plan.pressed(ramp=0.01)  # over the contact window: the contact weight
    np.testing.assert_allclose(w, plan.weight, atol=1e-15)
    np.testing.assert_array_equal(same[full], plan.offset[full])


def test_collision_check_sees_the_floor(assembly: Assembly) -> None:
    model = build_world(assembly, SceneSetup.load("door"))
    check = CollisionCheck(model, assembly)
    assert not check(np.zeros(7))
    q = np.array([0.0, 2.2, 0.0, 0.0, 0.0, 0.0, 0.0])  # the arm folded down into the floor
    assert check(q) or check(-q)


def test_unknown_scene_is_a_backend_error() -> None:
    with pytest.raises(BackendError, match="unknown scene"):
        find_scene("moon_base")


def test_a_scene_mjcf_that_is_not_there_is_a_backend_error(door_with) -> None:
    """task.toml's ``scene.mjcf`` names the scene's MJCF for every command (5dfb69b); a name
    with no file is refused naming the key, the value and the path looked for."""
    folder = door_with('mjcf = "scene.xml"', 'mjcf = "world.xml"')
    with pytest.raises(
        BackendError, match=r"task\.toml: scene\.mjcf = 'world\.xml': no file .*world\.xml$"
    ):
        SceneSetup.load(folder)


def test_payload_is_carried_by_the_tool(assembly: Assembly) -> None:
    model = build_world(assembly, SceneSetup.load(None))
    plain = MujocoPlant(model, assembly, PlantOptions())
    loaded = MujocoPlant(model, assembly, PlantOptions(payload_mass=1.5))
    assert loaded.model is not model  # a private copy; the shared world is untouched
    assert loaded.model.body_subtreemass[0] == pytest.approx(plain.model.body_subtreemass[0] + 1.5)
