"""The tasks through the full CAN path (the generated controller, ``run_task``): on the door
task the CAN twin in lock-step tracks within 1.5 x of the MuJoCo plant (read back from
run.json and log.npz), rides through 1 % frame loss and stops on a drive fault; the
pick-and-place robot (gripper tool node) places the object."""

from __future__ import annotations

import json
import uuid
from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can import CanConfig, CanFault, can_plant_factory
from flexauto.control import RunOptions, RunResult, run_task

REPO = Path(__file__).resolve().parents[1]
TRAJ = REPO / "tests" / "fixtures" / "control" / "door_traj.npz"
DOOR = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")

pytestmark = pytest.mark.slow


def _config() -> CanConfig:
    cfg = CanConfig.load(REPO / "configs" / "can_twin.toml")
    return cfg.with_(channel=f"door-{uuid.uuid4().hex[:8]}")


def _saved(result: RunResult, folder: Path) -> tuple[dict, dict[str, np.ndarray]]:
    """Save the run and read ``run.json`` and ``log.npz`` back."""
    result.save(folder)
    with np.load(folder / "log.npz") as z:
        log = {k: z[k] for k in z.files}
    return json.loads((folder / "run.json").read_text()), log


@pytest.fixture(scope="module")
def mujoco_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict[str, np.ndarray]]:
    return _saved(run_task(DOOR, TRAJ, scene="door"), tmp_path_factory.mktemp("mujoco"))


def test_door_task_on_the_can_twin_tracks_like_mujoco(mujoco_run, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    sim, sim_log = mujoco_run
    options = RunOptions(plant_factory=can_plant_factory(_config()))
    can, can_log = _saved(run_task(DOOR, TRAJ, scene="door", options=options), tmp_path)
    rms_sim = sim["tracking"]["position_error_mm"]["rms"]
    rms_can = can["tracking"]["position_error_mm"]["rms"]
    print(f"door task tracking RMS: MuJoCo {rms_sim:.4f} mm, CAN twin {rms_can:.4f} mm")
    assert not can["fault"] and rms_can <= 1.5 * rms_sim
    assert can_log["t"].shape == sim_log["t"].shape  # the same task, tick for tick
    joint_rms = np.sqrt(np.mean((can_log["q"] - sim_log["q"]) ** 2))
    assert joint_rms < 1e-3  # [rad]: the CAN path changes the motion by quantisation only


def test_door_task_with_one_percent_frame_loss_completes(mujoco_run) -> None:  # type: ignore[no-untyped-def]
    sim, _ = mujoco_run
    options = RunOptions(plant_factory=can_plant_factory(_config(), inject="drop:0.01"))
    can = run_task(DOOR, TRAJ, scene="door", options=options)
    assert not can.metrics["fault"]
    rms_sim = sim["tracking"]["position_error_mm"]["rms"]
    assert can.metrics["tracking"]["position_error_mm"]["rms"] <= 1.5 * rms_sim


def test_door_task_drive_fault_raises_can_fault() -> None:
    options = RunOptions(plant_factory=can_plant_factory(_config(), inject="fault:3@1.5s"))
    with pytest.raises(CanFault) as err:
        run_task(DOOR, TRAJ, scene="door", options=options)
    assert err.value.exit_code == 4 and err.value.node == 3


def test_pick_and_place_through_the_can_twin_places_the_object() -> None:
    fix = REPO / "tests" / "fixtures" / "control"
    grip = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,gripper")
    cfg = CanConfig.load(REPO / "configs" / "can_twin_gripper.toml")
    cfg = cfg.with_(channel=f"pp-{uuid.uuid4().hex[:8]}")
    options = RunOptions(settle=1.0, plant_factory=can_plant_factory(cfg))
    result = run_task(grip, fix / "pp_demo.npz", scene=fix / "pp_scene", options=options)
    assert not result.metrics["fault"]
    assert result.metrics["placement"]["position_error_mm"] <= 10.0
    assert result.metrics["placement"]["angle_error_deg"] <= 5.0


# mode 7: each drive closes its own position loop on the streamed q_d (0.565 mm), so the
# ratio to the generated controller's MuJoCo run (0.123 mm since k_v = 100; 0.220 mm before)
# grows when that controller gets stiffer
@pytest.mark.parametrize(
    ("config", "mode", "ratio"),
    [("lwa4p_powerball.toml", 7, 5.0), ("lwa4p_elmo.toml", 10, 1.5)],
)
def test_door_task_with_drive_profiles_completes_beside_mujoco(  # type: ignore[no-untyped-def]
    mujoco_run, tmp_path: Path, config: str, mode: int, ratio: float
) -> None:
    sim, _ = mujoco_run
    cfg = CanConfig.load(REPO / "configs" / config).with_(channel=f"p-{uuid.uuid4().hex[:8]}")
    options = RunOptions(plant_factory=can_plant_factory(cfg))
    can, _ = _saved(run_task(DOOR, TRAJ, scene="door", options=options), tmp_path)
    rms_sim = sim["tracking"]["position_error_mm"]["rms"]
    rms_can = can["tracking"]["position_error_mm"]["rms"]
    print(
        f"door task, {config} (mode {mode}): tracking RMS {rms_can:.4f} mm; MuJoCo {rms_sim:.4f} mm"
    )
    assert not can["fault"] and rms_can <= ratio * rms_sim
    assert can["backend"] == "can-twin" and can["can"]["drive_mode"] == mode
    assert ("streamed" in can["can"]["control"]) is (mode != 10)
    stats = can["can"]["stats"]
    assert stats["missed_cycles"] == 0 and stats["cycles"] > 1000
    assert set(stats["frames"]) == {str(n) for n in cfg.node_ids}
    assert all(
        f["lost"] == 0 and f["received"] == stats["cycles"] for f in stats["frames"].values()
    )
    assert {"p50", "p99", "max"} <= set(stats["sync_jitter_s"])
    assert 0.5 < can["can"]["busload"]["load"] < 0.8
