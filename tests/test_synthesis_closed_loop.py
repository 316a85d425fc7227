"""The closed-loop stage's verdict on runs that give no finite tracking error."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from flexauto.synthesis import closed_loop
from flexauto.synthesis.closed_loop import ClosedLoopOutcome, ClosedLoopStage
from flexauto.synthesis.report import _mm_or_none


def _task() -> Any:
    t = np.linspace(0.0, 1.0, 5)
    return SimpleNamespace(
        t=t, position=np.zeros((5, 3)), quaternion=np.tile([1.0, 0, 0, 0], (5, 1)), grip=None,
        folder=None,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("worst_mm", "eliminated"),
    [(0.5, False), (1.0, False), (1.5, True), (math.nan, True), (math.inf, True)],
)
def test_a_run_passes_only_with_a_finite_error_within_tolerance(
    monkeypatch: pytest.MonkeyPatch, worst_mm: float, eliminated: bool
) -> None:
    metrics = {"tracking": {"position_error_mm": {"max": worst_mm, "rms": worst_mm / 2}}}
    run = SimpleNamespace(metrics=metrics, ok=True)
    monkeypatch.setattr(closed_loop, "run_task", lambda *a, **k: run)
    monkeypatch.setattr(closed_loop.Assembly, "from_names", staticmethod(lambda *a: None))
    out = ClosedLoopStage(tolerance=1e-3).run(("base", "pen"), _task(), library=None)
    assert isinstance(out, ClosedLoopOutcome)
    assert bool(out.reason) is eliminated
    if not math.isfinite(worst_mm):
        assert "not finite" in out.reason


@pytest.mark.parametrize(
    ("fault", "collision", "said"),
    [
        ("velocity guard on joint m3_22_joint_1 (-1.8867) in phase p2p", "", "velocity guard"),
        ("", "m8_housing hits scene body door (1.2 mm) at t=3.272 s", "m8_housing hits"),
        ("", "", "torque above its limit"),
    ],
)
def test_a_run_that_fails_is_eliminated_whatever_it_tracked(
    monkeypatch: pytest.MonkeyPatch, fault: str, collision: str, said: str
) -> None:
    """What `flexauto run` calls a failed run (exit 3) does not pass closed loop, even with a
    small finite tracking error (a collision or a saturated drive can still track)."""
    metrics = {"tracking": {"position_error_mm": {"max": 0.2, "rms": 0.1}}, "fault": fault,
               "collision": collision}  # fmt: skip
    run = SimpleNamespace(metrics=metrics, ok=False)
    monkeypatch.setattr(closed_loop, "run_task", lambda *a, **k: run)
    monkeypatch.setattr(closed_loop.Assembly, "from_names", staticmethod(lambda *a: None))
    out = ClosedLoopStage(tolerance=1e-3).run(("base", "pen"), _task(), library=None)
    assert out.reason.startswith("closed-loop run failed: ") and said in out.reason
    assert out.max_error == pytest.approx(0.2e-3)


def test_non_finite_errors_are_written_as_null() -> None:
    assert _mm_or_none(0.0012345) == 1.2345
    assert _mm_or_none(math.nan) is None and _mm_or_none(math.inf) is None
