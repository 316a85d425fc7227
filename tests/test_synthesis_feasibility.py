"""check_assembly: the stages synthesis runs, for one fixed assembly (``flexauto check``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import flexauto.synthesis.feasibility as feasibility
from flexauto.assembly.assembly import Assembly
from flexauto.cli import main
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import StageOutcome
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.task import SynthesisTask, scenes_dir

ARM = "base,pb145,link350,pb145,link350,pb115,pen"
DOOR_TRAJ = Path(__file__).parent / "fixtures" / "control" / "door_traj.npz"


def _door() -> tuple[Assembly, ModuleLibrary, SynthesisTask]:
    library = ModuleLibrary.from_folder()
    task = SynthesisTask.from_files(DOOR_TRAJ, scenes_dir() / "door" / "task.toml")
    return Assembly.from_string(ARM, library), library, task


class _Refuses:
    """A time-scaling stage that eliminates every candidate (the path it cannot scale)."""

    name = "time scaling"

    def apply(self, candidates: list, task: object, library: object) -> StageOutcome:
        return StageOutcome.by_reason(candidates, self.name, lambda c: "toppra: infeasible")


def test_a_feasible_path_carries_the_ranked_duration_and_trajectory() -> None:
    report = check_assembly(*_door())
    assert report.feasible and report.timing == ""
    assert report.duration is not None and report.trajectory is not None
    assert report.duration == pytest.approx(float(report.trajectory["t"][-1]), abs=1e-9)
    assert "tau" in report.trajectory  # the dynamics replay ran on it


def test_a_path_the_time_scaling_eliminates_is_not_feasible(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(feasibility, "TimeScalingStage", _Refuses)
    report = check_assembly(*_door())
    assert not report.feasible
    assert report.timing == "time scaling: toppra: infeasible"
    assert report.duration is None and report.trajectory is None
    assert all(not p.problem for p in report.poses) and not report.collision
    code = main(["check", "--sequence", ARM, "--task", str(DOOR_TRAJ),
                 "--task-config", str(scenes_dir() / "door" / "task.toml")])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 3
    assert f"{ARM}: NOT feasible" in out and "  time scaling: toppra: infeasible" in out


def test_check_prints_the_duration_it_would_rank(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["check", "--sequence", ARM, "--task", str(DOOR_TRAJ),
                 "--task-config", str(scenes_dir() / "door" / "task.toml"), "--json"])  # fmt: skip
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["feasible"] and doc["timing"] == "" and doc["duration"] > 0
