"""Door task in contact on the MuJoCo twin; errors recomputed from log.npz by replay."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import ForcePulse, PlantOptions, SceneSetup, build_world
from flexauto.control import RunOptions, run_task
from flexauto.control.metrics import orientation_errors

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"
LOG_KEYS = {"t", "q", "qd", "tau", "q_d", "qd_d", "tcp_position", "tcp_quaternion",
            "ref_position", "ref_quaternion", "force"}  # fmt: skip
PULSE = ForcePulse.along(20.0, start=4.0, duration=0.1, axis=(0, 1, 0))

pytestmark = pytest.mark.slow


def _run(tmp: Path, options: RunOptions) -> tuple[dict[str, np.ndarray], dict, Assembly]:
    assembly = Assembly.from_string(SEQ)
    result = run_task(assembly, FIX / "door_traj.npz", scene="door", options=options)
    result.save(tmp)
    with np.load(tmp / "log.npz") as z:
        log = {k: z[k] for k in z.files}
    return log, result.metrics, assembly


@pytest.fixture(scope="module")
def nominal(tmp_path_factory: pytest.TempPathFactory):
    return _run(tmp_path_factory.mktemp("door"), RunOptions())


@pytest.fixture(scope="module")
def disturbed(tmp_path_factory: pytest.TempPathFactory):
    plant = dataclasses.replace(PlantOptions.realistic(pulses=(PULSE,)), payload_mass=1.0)
    return _run(
        tmp_path_factory.mktemp("door_mismatch"), RunOptions(plant=plant, payload_error=0.3)
    )


def _replay(log: dict[str, np.ndarray], assembly: Assembly) -> tuple[np.ndarray, np.ndarray]:
    """Tcp of the logged arm joints (tool joints nominal) through the scene's MuJoCo model."""
    model = build_world(assembly, SceneSetup.load("door"))
    data = mujoco.MjData(model)
    adr = [model.jnt_qposadr[model.joint(str(n)).id] for n in log["joint_names"]]
    arm = log["arm_index"]
    site = model.site("tcp").id
    pos, quat = np.empty((len(log["t"]), 3)), np.empty((len(log["t"]), 4))
    for k, q in enumerate(log["q"]):
        full = log["q_tool_nominal"].copy()
        full[arm] = q[arm]
        data.qpos[adr] = full
        mujoco.mj_kinematics(model, data)
        pos[k] = data.site_xpos[site]
        mujoco.mju_mat2Quat(quat[k], data.site_xmat[site])
    return pos, quat


def _errors(log, assembly):
    pos, quat = _replay(log, assembly)
    e_p = np.linalg.norm(pos - log["ref_position"], axis=1)
    e_o = np.rad2deg(orientation_errors(log["ref_quaternion"], quat))
    return e_p, e_o


def test_log_has_the_documented_arrays(nominal) -> None:
    log, metrics, _ = nominal
    assert set(log) >= LOG_KEYS
    T = len(log["t"])
    assert log["q"].shape == (T, 7) and log["q_d"].shape == (T, 6)
    assert log["tcp_quaternion"].shape == (T, 4) and log["force"].shape == (T,)
    for key in ("tracking", "torque", "contact_force", "timing", "pressing"):
        assert key in metrics


def test_timing_gives_the_loop_and_the_whole_call(nominal) -> None:
    log, metrics, _ = nominal
    t = metrics["timing"]
    simulated = len(log["t"]) * 0.002  # every logged tick advanced one period (no guard stop)
    assert t["real_time_factor"] == pytest.approx(simulated / t["loop_s"])
    assert t["run_real_time_factor"] == pytest.approx(simulated / t["run_s"])
    assert t["run_s"] == pytest.approx(t["setup_s"] + t["loop_s"] + t["checks_s"])
    assert t["setup_s"] > 0 and t["checks_s"] > 0
    assert t["run_real_time_factor"] < t["real_time_factor"] < t["real_time_factor_cpu"] * 1.5
    assert np.isfinite(t["plant_us_median"]) and t["plant_us_median"] > 0


def test_door_nominal_tracking_and_force(nominal) -> None:
    log, metrics, assembly = nominal
    e_p, e_o = _errors(log, assembly)
    pressing = (log["ref_index"] >= 0) & (log["contact"] >= 0.999)
    assert pressing.sum() * 0.002 > 5.0  # seconds of pressing
    rms = np.sqrt(np.mean(e_p[pressing] ** 2))
    assert rms <= 1.0e-3 and e_p[pressing].max() <= 3.0e-3
    assert np.sqrt(np.mean(e_o[pressing] ** 2)) <= 0.5
    # the replay agrees with what the run reported
    assert metrics["pressing"]["position_error_mm"]["rms"] == pytest.approx(rms * 1e3, rel=1e-6)
    force = log["force"][pressing]
    assert np.mean(np.abs(force - 20.0) <= 5.0) >= 0.9
    # the press-depth calibration took the contact's softness out: about 20 N, not 17.6 N
    assert abs(float(np.mean(force)) - 20.0) < 1.0
    assert metrics["press"]["correction_mm"] > 0.5
    assert np.all(log["force"][log["ref_index"] < 0] == 0.0)  # no contact during start-up
    assert not metrics["fault"]


def test_no_torque_above_its_limit(nominal) -> None:
    log, _, assembly = nominal
    model = build_world(assembly, SceneSetup.load("door"))
    for j, name in enumerate(log["joint_names"]):
        try:
            limit = model.actuator(str(name)).ctrlrange[1]
        except KeyError:  # the pen's passive slide has no actuator
            assert np.all(log["tau"][:, j] == 0.0)
            continue
        assert np.abs(log["tau"][:, j]).max() <= limit + 1e-9


def test_mismatch_and_pulse_stay_stable_and_settle(disturbed) -> None:
    log, metrics, assembly = disturbed
    assert not metrics["fault"]
    e_p, _ = _errors(log, assembly)
    track = log["ref_index"] >= 0
    assert np.sqrt(np.mean(e_p[track] ** 2)) <= 3.0e-3
    pulse = np.linalg.norm(log["pulse"], axis=1) > 0
    assert pulse.sum() == pytest.approx(50, abs=1)  # 100 ms at 500 Hz
    end = np.flatnonzero(pulse)[-1]
    after = slice(end + 250, end + 500)  # from 0.5 s after the pulse on
    assert e_p[after].max() < 1.0e-3
    assert log["contact"][end] >= 0.999  # the pulse hit while pressing
