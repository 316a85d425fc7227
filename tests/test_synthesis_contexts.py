"""Synthesis that also checks the other situations a robot will be run in (``contexts``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import Candidate, Elimination
from flexauto.synthesis.pipeline import CONTEXT_STAGES, EvalContext, evaluate, evaluate_timed
from flexauto.synthesis.task import SynthesisTask

PAPER_PEN = ("base", "pb145", "link350", "pb145", "link350", "pb115", "pen")


@pytest.fixture(scope="module")
def door() -> SynthesisTask:
    return SynthesisTask.from_scene("door")


def _ctx(task: SynthesisTask, library: ModuleLibrary, **contexts: SynthesisTask) -> EvalContext:
    return EvalContext(
        task, str(Path(library.root)), bool(library.repairs), tuple(contexts.items())
    )


def test_a_context_out_of_reach_eliminates_and_is_named(
    door: SynthesisTask, library: ModuleLibrary
) -> None:
    far = replace(door, position=np.asarray(door.position) + np.array([2.0, 0.0, 0.0]))
    res = evaluate(_ctx(door, library, far=far), PAPER_PEN)
    assert isinstance(res, Elimination)
    assert res.stage == "kinematic+static" == CONTEXT_STAGES[0]
    assert res.reason.startswith("context far: pose at t=0.000 s (step 0) not reached")


def test_a_context_equal_to_the_task_changes_nothing(
    door: SynthesisTask, library: ModuleLibrary
) -> None:
    alone, _ = evaluate_timed(_ctx(door, library), PAPER_PEN)
    both, times = evaluate_timed(_ctx(door, library, same=door), PAPER_PEN)
    assert isinstance(alone, Candidate) and isinstance(both, Candidate)
    assert set(times) == {"kinematic+static", "collision", "time scaling", "dynamics"}
    assert np.array_equal(alone.q_path, both.q_path)  # ranked on the task itself
    assert alone.trajectory is not None and both.trajectory is not None
    assert alone.metrics["duration"] == both.metrics["duration"]
