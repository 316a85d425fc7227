"""Pick-and-place with a contact grasp (no weld) in the shipped scene: the shipped situation
and two pick/place combinations no demonstration used (trajectories reproduced by the learned
task model, see tests/fixtures/control/README.md)."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import SceneSetup, build_world
from flexauto.control import RunOptions, run_task
from flexauto.control.placement import object_target, placement_error
from flexauto.geometry import SE3

FIX = Path(__file__).parent / "fixtures" / "control"
SCENE = "pick_place"
SEQ = "base,pb145,link350,pb145,link350,pb115,gripper"

pytestmark = pytest.mark.slow


def test_the_grasp_is_by_contact_only() -> None:
    model = build_world(Assembly.from_string(SEQ), SceneSetup.load(SCENE))
    assert model.neq == 0  # no weld or other equality constraint holds the object


@pytest.mark.parametrize("case", ["pp_shipped", "pp_combo1", "pp_combo2"])
def test_object_placed_within_10_mm_and_5_deg(case: str, tmp_path: Path) -> None:
    result = run_task(
        Assembly.from_string(SEQ), FIX / f"{case}.npz", scene=SCENE, options=RunOptions(settle=1.0)
    )
    result.save(tmp_path)
    with np.load(tmp_path / "log.npz") as z:
        obj, grip_force, ref_index = z["object_pose"], z["force"], z["ref_index"]
    with np.load(FIX / f"{case}.npz") as z:
        frames = json.loads(str(z["frames_json"]))["frames"]
    pick = SE3.from_pos_quat(frames["pick"]["position"], frames["pick"]["quaternion"])
    place = SE3.from_pos_quat(frames["place"]["position"], frames["place"]["quaternion"])
    # the object starts on the pick pad (the scene was moved to this case's frames)
    assert np.linalg.norm(obj[0, :2] - pick.translation[:2]) < 1e-3
    # the target: where the object rested when the task began, carried to the place frame
    # (it settles into its shelf's contact in the first milliseconds, as on the place shelf)
    rest = int(np.argmax(ref_index >= 0))
    assert 5e-5 < obj[0, 2] - obj[rest, 2] < 5e-4
    err = placement_error(obj[-1], object_target(obj[rest], pick, place))
    assert err["position_error_mm"] <= 10.0 and err["angle_error_deg"] <= 5.0
    assert abs(obj[-1, 2] - object_target(obj[rest], pick, place).translation[2]) < 5e-5
    assert result.metrics["placement"]["position_error_mm"] == pytest.approx(
        err["position_error_mm"]
    )
    # it was carried, not pushed: lifted well above the shelves mid-task, squeezed by the fingers
    mid = np.flatnonzero(ref_index >= 0)
    mid = mid[len(mid) // 2]
    assert obj[mid, 2] > obj[0, 2] + 0.08
    assert grip_force[mid] > 10.0
    assert not result.metrics["fault"] and not result.metrics["torque"]["above_limit"]
    # the fingers squeezing the object are no touch of the scene (the object is not a scene
    # collision body): the run did its task by flexauto run's verdict
    assert result.ok and result.metrics["touch"]["ticks"] == 0, result.failure


def test_scene_moves_to_the_task_frames() -> None:
    a = Assembly.from_string(SEQ)
    setup = SceneSetup.load(SCENE)
    shipped = build_world(a, setup)
    d0 = mujoco.MjData(shipped)
    mujoco.mj_forward(shipped, d0)
    offset = d0.body("object").xpos - d0.site("pick").xpos  # object relative to its pad
    pick = SE3.from_pos_quat([0.33, -0.23, 0.16], [1, 0, 0, 0])
    model = build_world(a, setup, {"pick": pick})
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.site("pick").xpos, pick.translation, atol=1e-12)
    R = setup.frames["pick"].rotation
    np.testing.assert_allclose(data.body("object").xpos, pick.translation + R.T @ offset, atol=1e-9)
