"""``flexauto run`` end to end, and its bad-input handling."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rerun.chunk

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.robot_dir import assembly_summary, write_atomic
from flexauto.cli import main
from flexauto.modules.library import ModuleLibrary

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("robot")
    library = ModuleLibrary.from_folder()
    summary = assembly_summary(Assembly.from_string(SEQ, library), library)
    write_atomic(folder / "assembly.json", json.dumps(summary))
    return folder


@pytest.mark.slow
def test_run_writes_every_output(robot: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    code = main(["run", "--robot", str(robot), "--task", str(FIX / "door_traj.npz"),
                 "--scene", "door", "--backend", "sim", "--out", str(out), "--rerun",
                 "--disturb", "20@3.0:0.1:y", "--payload-error", "0.3",
                 "--disturb", "5@100"])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0, text
    assert "tracking: position RMS" in text and "pressing: force" in text
    # a pulse after the run's end was listed in run.json as if applied, and nothing said so
    assert "warning: --disturb 5@100 starts at task time 100 s, after the run's end (" in text
    assert "--disturb 20@3.0:0.1:y starts" not in text
    for name in ("run.json", "log.npz", "tracking.png", "run.rrd"):
        assert (out / name).stat().st_size > 0
    doc = json.loads((out / "run.json").read_text())
    assert doc["sequence"] == SEQ and doc["model_error"]["payload"] == 0.3
    tr, timing = doc["tracking"], doc["timing"]
    assert {"rms", "max"} <= set(tr["position_error_mm"]) | set(tr["orientation_error_deg"])
    assert len(doc["torque"]["peak_over_limit"]) == 7
    assert {"tick_us_median", "tick_us_p99", "real_time_factor"} <= set(timing)
    assert {"mean_n", "fraction_within"} <= set(doc["contact_force"])
    with np.load(out / "log.npz") as z:
        assert z["pulse"].any()
    chunks = list(rerun.chunk.RrdReader(out / "run.rrd").stream())
    paths = {str(c.entity_path) for c in chunks}
    assert "/signals/position_error_mm" in paths and "/world/reference" in paths
    assert any(p.startswith("/world/robot/") for p in paths)
    assert any(p.startswith("/world/scene/") for p in paths)
    assert "/world/task_gaussians" in paths


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--scene", "moon"], "unknown scene"),
        (["--backend", "can"], "--hardware"),
        (["--disturb", "lots"], "F@T"),
        (["--gain", "kq=3"], "unknown gain"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(robot: Path, tmp_path: Path, capsys, extra, message):
    code = main(["run", "--robot", str(robot), "--task", str(FIX / "door_traj.npz"),
                 "--out", str(tmp_path), *extra])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_missing_files_are_bad_input(robot: Path, tmp_path: Path, capsys) -> None:
    assert main(["run", "--robot", str(robot), "--task", str(tmp_path / "none.npz"),
                 "--out", str(tmp_path)]) == 2  # fmt: skip
    assert main(["run", "--robot", str(tmp_path), "--task", str(FIX / "door_traj.npz"),
                 "--out", str(tmp_path)]) == 2  # fmt: skip
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=np.arange(3.0))
    assert main(["run", "--robot", str(robot), "--task", str(bad), "--out", str(tmp_path)]) == 2
    assert "missing array" in capsys.readouterr().err


@pytest.mark.slow
def test_a_plant_fault_stops_the_run_with_its_exit_code_and_the_log(robot: Path, tmp_path: Path):
    pytest.importorskip("flexauto.backends.can.factory")
    out = tmp_path / "can"
    code = main(["run", "--robot", str(robot), "--task", str(FIX / "door_traj.npz"),
                 "--scene", "door", "--backend", "can-twin", "--inject", "fault:3@1.5s",
                 "--out", str(out), "--quiet"])  # fmt: skip
    assert code == 4
    doc = json.loads((out / "run.json").read_text())
    # the log goes on after the fault until every axis is at rest (within 0.3 s)
    assert "drive-fault" in doc["fault"] and 1.5 <= doc["sim_time_s"] <= 1.8
    assert doc["backend"] == "can-twin" and doc["can"]["stop"]["at_rest"]
    with np.load(out / "log.npz") as z:
        assert 1.5 <= z["t"][-1] <= 1.8


def test_run_refuses_a_task_check_rejects(robot: Path, tmp_path: Path, capsys) -> None:
    """One verdict for a task: what `check` rejects, `run` (ranked timing) does not run."""
    from flexauto.synthesis.task import scenes_dir

    door = scenes_dir() / "door"
    gt = np.load(door / "ground_truth.npz")
    traj = tmp_path / "far.npz"
    far = gt["position"] + np.array([3.0, 0.0, 0.0])  # out of this robot's reach
    np.savez(traj, t=gt["t"], position=far, quaternion=gt["quaternion"])
    code = main(["check", "--robot", str(robot), "--task", str(traj),
                 "--task-config", str(door / "task.toml")])  # fmt: skip
    checked = capsys.readouterr().out
    assert code == 3 and "NOT feasible" in checked
    out = tmp_path / "run"
    code = main(["run", "--robot", str(robot), "--task", str(traj), "--scene", "door",
                 "--backend", "sim", "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 3, text
    assert text.startswith("not run: the kinematic+static stage eliminates this robot")
    reason = text.split("on this task: ", 1)[1].split(" (the verdict of flexauto check", 1)[0]
    assert reason.startswith("pose at t=0.000 s (step 0) not reached")
    assert reason in checked  # word for word what check printed
    assert not (out / "run.json").exists()
