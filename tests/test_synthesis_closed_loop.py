"""The closed-loop stage's verdict on runs that give no finite tracking error."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from flexauto.control.result import RunResult
from flexauto.control.verdict import TRACKING_LIMIT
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
    run = RunResult({"t": np.zeros(3)}, metrics)
    assert run.ok  # by flexauto run's verdict; the stage's bar is tighter
    monkeypatch.setattr(closed_loop, "run_task", lambda *a, **k: run)
    monkeypatch.setattr(closed_loop.Assembly, "from_names", staticmethod(lambda *a: None))
    out = ClosedLoopStage(tolerance=1e-3).run(("base", "pen"), _task(), library=None)
    assert isinstance(out, ClosedLoopOutcome)
    assert bool(out.reason) is eliminated
    if not math.isfinite(worst_mm):
        assert "not finite" in out.reason


_TOUCH = {"ticks": 9, "text": "m5_ball hits scene body post from t=8.908 s, 0.02 s in contact, "
          "up to 0.48 mm deep"}  # fmt: skip
_HELD = {"longest_s": 4.39, "joint": "m1_j1", "from_s": 9.272}


@pytest.mark.parametrize(
    ("entries", "said"),
    [
        ({"fault": "velocity guard on joint m3_22_joint_1 (-1.8867) in phase p2p"},
         "velocity guard"),
        ({"collision": "m8_housing hits scene body door (1.2 mm) at t=3.272 s",
          "collision_ticks": 3}, "m8_housing hits"),
        ({"torque": {"above_limit": True}}, "torque above its limit"),
        ({"touch": _TOUCH, "torque": {"above_limit": False, "held_at_limit": _HELD}},
         "touching: m5_ball hits scene body post from t=8.908 s"),
        ({"torque": {"above_limit": False, "held_at_limit": _HELD}},
         "torque saturated: m1_j1 at its limit for 4.39 s"),
    ],
)  # fmt: skip
def test_a_run_that_fails_is_eliminated_whatever_it_tracked(
    monkeypatch: pytest.MonkeyPatch, entries: dict[str, Any], said: str
) -> None:
    """What `flexauto run` calls a failed run (exit 3) does not pass closed loop, even with a
    small finite tracking error (a collision or a saturated drive can still track), and the
    stage says the run's reason."""
    metrics = {"tracking": {"position_error_mm": {"max": 0.2, "rms": 0.1}}, **entries}
    run = RunResult({"t": np.zeros(3)}, metrics)
    assert not run.ok and said in run.failure
    monkeypatch.setattr(closed_loop, "run_task", lambda *a, **k: run)
    monkeypatch.setattr(closed_loop.Assembly, "from_names", staticmethod(lambda *a: None))
    out = ClosedLoopStage(tolerance=1e-3).run(("base", "pen"), _task(), library=None)
    assert out.reason.startswith("closed-loop run failed: ") and said in out.reason
    assert out.max_error == pytest.approx(0.2e-3)


def test_a_run_that_only_touches_passes_as_check_would(monkeypatch: pytest.MonkeyPatch) -> None:
    """A touch shallower than the rule set's 1 mm (one tick, 1 um) is no collision for
    ``check``, so the stage passes a run whose only blemish it is (it eliminated it)."""
    graze = {"ticks": 1, "deepest_mm": 1e-3, "text": "m4_link hits scene body post from "
             "t=7.620 s, 0.00 s in contact, up to 0.00 mm deep"}  # fmt: skip
    metrics = {"tracking": {"position_error_mm": {"max": 0.6, "rms": 0.2}}, "touch": graze}
    run = RunResult({"t": np.zeros(3)}, metrics)
    assert run.ok, run.failure
    monkeypatch.setattr(closed_loop, "run_task", lambda *a, **k: run)
    monkeypatch.setattr(closed_loop.Assembly, "from_names", staticmethod(lambda *a: None))
    out = ClosedLoopStage(tolerance=1e-3).run(("base", "pen"), _task(), library=None)
    assert out.reason == "" and out.max_error == pytest.approx(0.6e-3)


@pytest.mark.parametrize("final_mm", [0.002, 12.0])
def test_the_stage_and_the_run_agree_on_tracking(
    monkeypatch: pytest.MonkeyPatch, final_mm: float
) -> None:
    """5 mm off on the way, ending on the last pose: the run did its task (ok, exit 0) but the
    stage ranks on 1 mm; ending 12 mm off: the run failed (beyond its 10 mm bar) and the
    stage eliminates it with the run's reason."""
    metrics = {"tracking": {"position_error_mm": {"max": max(5.0, final_mm), "rms": 2.0},
                            "final_position_error_mm": final_mm}}  # fmt: skip
    run = RunResult({"t": np.zeros(3)}, metrics)
    monkeypatch.setattr(closed_loop, "run_task", lambda *a, **k: run)
    monkeypatch.setattr(closed_loop.Assembly, "from_names", staticmethod(lambda *a: None))
    out = ClosedLoopStage(tolerance=1e-3).run(("base", "pen"), _task(), library=None)
    assert closed_loop.DEFAULT_TOLERANCE < TRACKING_LIMIT
    assert run.ok is (final_mm <= TRACKING_LIMIT * 1e3)
    if run.ok:
        assert out.reason.startswith("closed-loop tracking error 5.000 mm > 1.000 mm")
    else:
        assert out.reason.startswith("closed-loop run failed: unfinished: the tcp ended 12.0 mm")


def test_non_finite_errors_are_written_as_null() -> None:
    assert _mm_or_none(0.0012345) == 1.2345
    assert _mm_or_none(math.nan) is None and _mm_or_none(math.inf) is None
