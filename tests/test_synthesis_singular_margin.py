"""The time scaling refuses a pressing path that passes nearer a singularity of the
controller's Jacobian than ``SINGULAR_FLOOR`` (half the CLIK's damping threshold)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends.scene import SceneSetup
from flexauto.control.clik import Clik
from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.geometry import SE3
from flexauto.modules.library import ModuleLibrary
from flexauto.pipeline import validate
from flexauto.pipeline.learning import learn_scene
from flexauto.synthesis import singular_margin
from flexauto.synthesis.candidate import CandidateArm
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.singular_margin import (
    SINGULAR_FLOOR,
    controller_sigma,
    pressing_sigma,
    singular_failure,
)
from flexauto.synthesis.task import SynthesisTask

DOOR_BEST = "base,pb145,link350,link350,link350,pb145,link350,pb115,pen"  # the demo's best
FIVE_AXIS = "base,pb145,link350,pb145,link350,pb115,pen"  # 6 joints: CLIK tracks 6 rows
FOUR_AXIS = "base,pb145,link350,pb115,pen"  # 4 joints: the CLIK frees the tool axis


@pytest.mark.parametrize("sequence", [DOOR_BEST, FOUR_AXIS])
def test_controller_sigma_is_the_clik_s_own(library: ModuleLibrary, sequence: str) -> None:
    """The singular value the stage judges is the one the run's CLIK damps by (its
    ``σ_min`` of eq. (1), the tool-axis rows projected where it frees them)."""
    assembly = Assembly.from_string(sequence, library)
    arm = ControlModel.from_assembly(assembly, SE3.identity())
    cand = CandidateArm.build(assembly)
    clik = Clik(arm, Gains())
    rng = np.random.default_rng(3)
    idx = arm.arm
    q_arm = rng.uniform(arm.lower[idx] * 0.8, arm.upper[idx] * 0.8, (12, idx.size))
    full = np.tile(arm.q_tool_nominal, (12, 1))
    full[:, idx] = q_arm
    row = [0.0] * 15 + [1.0, 0.0, 0.0, 0.0]
    theirs = [clik._eq1(q, np.zeros(idx.size), row)[1] for q in q_arm]
    np.testing.assert_allclose(controller_sigma(cand, full), theirs, rtol=1e-9, atol=1e-12)


def test_a_task_that_does_not_press_is_not_judged(library: ModuleLibrary) -> None:
    task = SynthesisTask.from_scene("pick_place")
    arm = CandidateArm.for_task(Assembly.from_string(FIVE_AXIS[:-3] + "gripper", library), task)
    traj = {"q": np.tile(arm.q_open, (3, 1)), "t": np.arange(3.0), "step": np.zeros(3, int)}
    assert pressing_sigma(arm, task, traj) is None
    assert singular_failure(None) == ""


def test_the_failure_names_the_value_the_time_and_the_floor() -> None:
    assert singular_failure((SINGULAR_FLOOR, 1.0)) == ""
    why = singular_failure((0.0070, 2.36))
    assert "sigma_min 0.0070 at t=2.360 s" in why and "< 0.01" in why


def test_the_shipped_door_best_presses_clear_of_the_floor_and_records_it(
    library: ModuleLibrary, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The shipped door task: the best's ranked path keeps sigma_min 0.029 (the floor 0.01),
    so it ranks as before; raised above it, the floor eliminates it in the time scaling."""
    task = SynthesisTask.from_scene("door")
    assembly = Assembly.from_string(DOOR_BEST, library)
    report = check_assembly(assembly, library, task)
    assert report.feasible and report.trajectory is not None
    arm = CandidateArm.for_task(assembly, task)
    sigma = pressing_sigma(arm, task, report.trajectory)
    assert sigma is not None and sigma[0] == pytest.approx(0.0293, abs=5e-4)
    monkeypatch.setattr(singular_margin, "SINGULAR_FLOOR", 0.04)
    refused = check_assembly(assembly, library, task)
    assert not refused.feasible
    assert refused.timing.startswith("time scaling: presses near a singularity: ")
    assert "sigma_min 0.0293" in refused.timing


def test_a_validate_context_the_run_cannot_press_is_refused_by_check(
    library: ModuleLibrary, tmp_path: Path
) -> None:
    """``validate --scene door --contexts 6 --seed 0`` context 3 on the demo's best: its
    ranked path passes the wrist singularity at sigma_min 0.0070; check passed it and the run
    on its ranked law pressed 2.08 mm RMS (> 1 mm: the calibrated reference needs m5_j1 at
    2x its velocity limit). Now check refuses it."""
    setup = SceneSetup.load("door")
    assert setup.folder is not None
    _, model = learn_scene(setup.folder / "demos")
    frames = validate.sample_contexts(setup, 6, 0)[3]
    job = validate._job(3, frames, model, DOOR_BEST, setup.folder)
    np.savez(tmp_path / "traj.npz", **job["traj"])
    task = SynthesisTask.from_files(tmp_path / "traj.npz", setup.folder / "task.toml")
    report = check_assembly(Assembly.from_string(DOOR_BEST, library), library, task)
    assert not report.feasible
    assert "presses near a singularity" in report.timing
    assert "sigma_min 0.0070" in report.timing
