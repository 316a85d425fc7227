"""The pipelines learn as ``flexauto learn`` does, with its report."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from flexauto.cli import main
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.model import TaskModel
from flexauto.pipeline.learning import heldout_line, learn_scene, learning_notes
from flexauto.synthesis.task import scenes_dir

DOOR = scenes_dir() / "door"


@pytest.fixture(scope="module")
def door_model() -> TaskModel:
    return learn_scene(DOOR / "demos")[1]


def test_same_estimator_and_selection_as_learn(door_model: TaskModel, tmp_path: Path) -> None:
    assert door_model.report["estimator"] == dataclasses.asdict(CovarianceEstimator())
    assert "scores_mm" in door_model.report["selection"]  # held-out selection, not BIC
    assert main(["learn", str(DOOR / "demos"), "--out", str(tmp_path / "m.npz")]) == 0
    learned = TaskModel.load(tmp_path / "m.npz")
    assert learned.n_components == door_model.n_components
    assert learned.report["estimator"] == door_model.report["estimator"]
    assert learned.report["heldout"] == door_model.report["heldout"]
    assert learned.notes == door_model.notes


def test_notes_carry_learns_warnings_and_heldout_figures(door_model: TaskModel) -> None:
    notes = learning_notes(door_model)
    assert notes[: len(door_model.notes)] == [f"warning: {n}" for n in door_model.notes]
    rows = door_model.report["heldout"]
    worst = max(max(r["start_mm"], r["end_mm"]) for r in rows)
    assert notes[-1] == heldout_line(door_model)
    assert notes[-1].startswith(f"each of 3 demonstrations left out and reproduced: worst "
                                f"start/end {worst:.1f} mm")  # fmt: skip
    assert "% of held-out points inside the 2σ tube" in notes[-1]
    calibrated = 100 * door_model.report["tube_calibrated"]
    assert notes[-1].endswith(f"{calibrated:.1f} % after scaling its covariance by "
                              f"{door_model.tube_scale:.3g}")  # fmt: skip


def test_no_heldout_line_without_the_check(door_model: TaskModel) -> None:
    bare = dataclasses.replace(door_model, report={}, notes=("EM stopped early",))
    assert heldout_line(bare) == ""
    assert learning_notes(bare) == ["warning: EM stopped early"]


def test_validation_report_keeps_the_notes(tmp_path: Path) -> None:
    from flexauto.pipeline.validate import ValidationReport

    doc = json.loads(ValidationReport("door", "x", (), ("a", "b")).save(tmp_path).read_text())
    assert doc["notes"] == ["a", "b"] and doc["contexts"] == 0
