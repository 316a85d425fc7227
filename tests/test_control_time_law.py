"""The time law a run executes (control/time_law.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.control.time_law import MATCH_TOLERANCE, TimeLaw, ranked_time_law
from flexauto.errors import ControlError


def _task() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 8.0, 81)
    p = np.column_stack([np.sin(t / 3), np.cos(t / 4), 0.1 * t])
    ang = 0.1 * t
    q = np.column_stack([np.cos(ang / 2), np.zeros_like(t), np.zeros_like(t), np.sin(ang / 2)])
    return t, p, q


def _law_arrays(t_task: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    run_t = np.arange(0.0, 4.0 + 1e-9, 0.004)
    phase = 0.5 - 0.5 * np.cos(np.pi * run_t / 4.0)  # slow, fast, slow
    idx = np.arange(0, 81, 8)
    return {
        "t": run_t, "task_time": 8.0 * phase, "task_span": np.array([0.0, 8.0]),
        "q": np.column_stack([phase, -phase]), "sample_time": t_task[idx],
        "sample_position": p[idx],
    }  # fmt: skip


def test_the_law_retimes_the_task_through_its_phase() -> None:
    t, p, q = _task()
    law = TimeLaw.from_joint_trajectory(_law_arrays(t, p))
    assert law.duration == pytest.approx(4.0) and law.q_start is not None
    grid, pos, quat, sig = law.apply(t, p, q, {"grip": t / 8.0})
    assert grid[-1] == pytest.approx(4.0)
    phase = 0.5 - 0.5 * np.cos(np.pi * grid / 4.0)
    expect = np.column_stack([np.sin(8 * phase / 3), np.cos(8 * phase / 4), 0.8 * phase])
    assert np.abs(pos - expect).max() < 1e-4
    assert np.allclose(np.linalg.norm(quat, axis=1), 1.0)
    assert np.allclose(sig["grip"], phase, atol=1e-9)
    # the same task reproduced at another duration is the same task (phase), another is not
    assert law.mismatch(t * 0.9, p) < 1e-9
    assert law.mismatch(t, p + np.array([0.0, 0.0, 2 * MATCH_TOLERANCE])) > MATCH_TOLERANCE
    slow = law.stretched(1.5)
    assert slow.duration == pytest.approx(6.0) and np.array_equal(slow.phase, law.phase)
    path = law.joint_path(np.array([0.0, 2.0, 4.0]))
    assert path is not None and np.allclose(path[:, 0], [0.0, 0.5, 1.0])
    assert TimeLaw.uniform(3.0).joint_path(np.zeros(1)) is None


def test_smooth_signals_are_re_timed_by_pchip_the_others_linearly() -> None:
    """A contact weight rising over a few coarse samples: linear interpolation has a kink at
    every sample (an acceleration spike once it moves the reference); PCHIP is C1 and keeps
    the samples' range and monotony."""
    t, p, q = _task()
    law = TimeLaw.from_joint_trajectory(_law_arrays(t, p))
    w = np.clip((t - 3.0) / 0.4, 0.0, 1.0)  # 0 -> 1 over 4 samples (0.1 s apart)
    signals = {"contact": w, "grip": w}

    def kinks(dt: float) -> tuple[float, float]:
        """Largest change of slope between grid steps [1/s], smoothed and linear."""
        grid, _, _, sig = law.apply(t, p, q, signals, dt=dt, smooth=("contact",))
        tau = 8.0 * np.interp(grid, law.t, law.phase)  # the task time at each grid point
        np.testing.assert_allclose(sig["grip"], np.interp(tau, t, w), atol=1e-9)
        smooth = sig["contact"]
        assert smooth.min() >= 0.0 and smooth.max() <= 1.0
        assert np.all(np.diff(smooth[(tau > 3.0) & (tau < 3.4)]) >= 0.0)
        return tuple(float(np.abs(np.diff(np.diff(v) / np.diff(tau))).max())
                     for v in (smooth, sig["grip"]))  # type: ignore[return-value]  # fmt: skip

    coarse, fine = kinks(0.004), kinks(0.001)
    # C1: the change of slope per step shrinks with the step; a kink's does not
    assert fine[0] < 0.35 * coarse[0]
    assert fine[1] > 1.0 and fine[0] < 0.25 * fine[1]  # the ramp slope 2.5/s: a jump
    _, _, _, same = law.apply(t, p, q, signals)
    np.testing.assert_array_equal(same["contact"], same["grip"])  # default: all linear


def test_ranked_time_law_of_a_robot_folder(tmp_path: Path) -> None:
    t, p, _ = _task()
    law, why = ranked_time_law(tmp_path, t, p)
    assert law is None and "no joint_trajectory.npz" in why
    np.savez(tmp_path / "joint_trajectory.npz", **_law_arrays(t, p))
    law, why = ranked_time_law(tmp_path, t, p)
    assert law is not None and why == ""
    law, why = ranked_time_law(tmp_path, t, p + 0.1)
    assert law is None and "differs" in why


def test_an_old_or_broken_joint_trajectory_is_named(tmp_path: Path) -> None:
    t, p, _ = _task()
    old = {k: v for k, v in _law_arrays(t, p).items() if k != "task_time"}
    with pytest.raises(ControlError, match="task_time"):
        TimeLaw.from_joint_trajectory(old)
    (tmp_path / "joint_trajectory.npz").write_text("not an npz")
    with pytest.raises(ControlError, match="joint_trajectory"):
        ranked_time_law(tmp_path, t, p)
