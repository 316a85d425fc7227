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
from flexauto.backends.disturbance import ForcePulse
from flexauto.backends.mujoco_plant import PlantOptions
from flexauto.control import RunOptions, RunResult, run_task
from flexauto.control.metrics import run_metrics
from flexauto.control.verdict import SATURATION_TIME, run_failure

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
    # the run did its task: in mode 7 the torque rules judge what the drives applied (the
    # controller's unsent torques sat at m1_j2's limit for 0.24 s: 'run FAILED' before)
    assert can["failure"] == ""
    if mode == 10:
        assert "judged" not in can["torque"]  # the commanded torques are what is applied
    else:
        assert can["torque"]["judged"] == "applied"
        assert can["torque"]["source"].startswith("the twin's drive model")
        assert max(can["torque"]["peak_over_limit"]) < 1.0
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


def test_position_mode_drives_that_saturate_fail_the_run(tmp_path: Path) -> None:
    """Mode 7 with 0x6077 in the transmit PDOs (as real drives report it): a 250 N push on
    the tool for 0.5 s holds m3_j2's drive at its torque limit for ~0.49 s: the run fails."""
    cfg = CanConfig.load(REPO / "configs" / "lwa4p_powerball.toml")
    cfg = cfg.with_(channel=f"s-{uuid.uuid4().hex[:8]}", torque_actual=True)
    pulse = ForcePulse.parse("250@1:0.5:z")
    options = RunOptions(plant=PlantOptions(pulses=(pulse,)), plant_factory=can_plant_factory(cfg))
    can, log = _saved(run_task(DOOR, TRAJ, scene="door", options=options), tmp_path)
    torque = can["torque"]
    assert torque["judged"] == "applied" and torque["source"].startswith("0x6077")
    assert can["failure"].startswith("torque saturated: m3_j2 at its limit")
    assert torque["held_at_limit"]["longest_s"] >= SATURATION_TIME
    assert log["tau_applied"].shape == log["tau"].shape


def test_position_mode_without_applied_torques_says_the_rules_were_not_applied() -> None:
    """No applied torque reported (real drives, 0x6077 not mapped): the torque rules are not
    applied, run.json says so and why, and the commanded figures stay under ``commanded``."""
    t = np.arange(200) * 0.002
    tau = np.zeros((200, 2))
    tau[:, 0] = 5.0  # the controller's command at its limit for the whole run
    log = {
        "t": t,
        "ref_index": np.arange(200),
        "tcp_position": np.zeros((200, 3)),
        "ref_position": np.zeros((200, 3)),
        "tcp_quaternion": np.tile([1.0, 0, 0, 0], (200, 1)),
        "ref_quaternion": np.tile([1.0, 0, 0, 0], (200, 1)),
        "tau": tau,
        "force": np.zeros(200),
        "contact": np.zeros(200),
    }
    peak = [5.0, 5.0]
    assert run_failure(run_metrics(log, peak)).startswith("torque saturated")
    why = "the drives close their own position loop (mode 7) and ..."
    m = run_metrics(log, peak, drive_torque=(None, why, np.zeros(2)))
    assert m["torque"]["judged"] == "none" and m["torque"]["source"] == why
    assert m["torque"]["commanded"]["held_at_limit"]["longest_s"] == pytest.approx(0.4)
    assert "held_at_limit" not in m["torque"] and "above_limit" not in m["torque"]
    assert run_failure(m) == ""
    # reported torques (1 N m steps) within half a step of the limit count as at it
    applied = np.where(tau > 0, 4.6, 0.0)
    m = run_metrics(log, peak, drive_torque=(applied, "0x6077", np.ones(2)))
    assert run_failure(m).startswith("torque saturated: joint 0")
