"""Whether a run did its task (flexauto.control.verdict) and the figures it reads: the longest
hold at a torque limit while tracking (metrics.held_at_limit) and the touches (touch_summary)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from flexauto.control.metrics import held_at_limit
from flexauto.control.result import RunResult
from flexauto.control.verdict import (
    PATH_SIGMAS,
    SATURATION_TIME,
    TRACKING_LIMIT,
    path_summary,
    run_failure,
    touch_summary,
    tube_radius,
)

T = np.arange(200) * 0.002  # (200,) ticks of 2 ms [s]


def test_the_longest_hold_at_a_limit_counts_tracking_ticks_of_active_joints() -> None:
    tau = np.zeros((200, 3))  # (T, nv): joint 2 is passive (limit 0), never counted
    tau[10:30, 0] = -5.0  # 20 ticks at -limit
    tau[50:120, 1] = 2.0  # 70 ticks at +limit, of which 60 while tracking
    tau[:, 2] = 1.0
    tau[130:190, 0] = 4.999  # just below the limit: not clipped
    tracking = np.ones(200, dtype=bool)
    tracking[110:] = False
    held = held_at_limit(T, tau, [5.0, 2.0, 0.0], tracking, ["a", "b", "pen"])
    assert held == {"longest_s": 0.12, "joint": "b", "from_s": 0.1}
    assert held_at_limit(T, tau, [5.0, 2.0, 0.0], np.zeros(200, dtype=bool))["longest_s"] == 0.0
    assert held_at_limit(T, tau[:, :1], [5.0], tracking)["joint"] == "joint 0"


def test_a_touch_says_what_touched_what_when_and_how_deep() -> None:
    depth = np.zeros(200)  # (T,) [m]
    what = [""] * 200
    depth[40:60], what[40:60] = 0.2e-3, ["m4_link hits scene body post"] * 20
    depth[55], what[55] = 0.48e-3, "m5_ball hits scene body post"
    touch = touch_summary(T, depth, what)
    assert touch["ticks"] == 20 and touch["first"] == "m4_link hits scene body post"
    assert touch["text"] == (
        "m4_link hits scene body post from t=0.080 s, 0.04 s in contact, up to 0.48 mm deep "
        "(m5_ball hits scene body post at t=0.110 s)"
    )
    assert touch_summary(T, np.zeros(200), [""] * 200) == {"ticks": 0, "text": ""}


def _metrics(**entries: Any) -> dict[str, Any]:
    """A passing run's metrics with ``entries`` replaced."""
    out: dict[str, Any] = {
        "fault": "",
        "collision_ticks": 0,
        "collision": "",
        "touch": {"ticks": 0, "text": ""},
        "torque": {"above_limit": False,
                   "held_at_limit": {"longest_s": 0.032, "joint": "m1_j2", "from_s": 9.7}},
        "tracking": {"position_error_mm": {"rms": 0.1, "max": 0.85},
                     "final_position_error_mm": 0.001},
    }  # fmt: skip
    out.update(entries)
    return out


HELD = {"longest_s": SATURATION_TIME, "joint": "m1_j1", "from_s": 9.272}
# one tick 1 um deep: a closed-loop candidate grazing a body check let pass (check: <= 1 mm)
GRAZE = touch_summary(T, np.where(np.arange(200) == 50, 1e-6, 0.0),
                      ["m4_link hits scene body post"] * 200)  # fmt: skip


@pytest.mark.parametrize(
    ("entries", "failure"),
    [
        ({}, ""),
        ({"fault": "velocity guard on joint m1_j2 (1.9) in phase p2p"},
         "velocity guard on joint m1_j2 (1.9) in phase p2p"),
        ({"collision_ticks": 4, "collision": "m3_ball hits scene body post (1.0 mm) at t=6.1 s",
          "touch": {"ticks": 9, "text": "m4_link ..."}},
         "m3_ball hits scene body post (1.0 mm) at t=6.1 s"),
        # touching below the 1 mm rule is no failure (check allows it too), even one tick
        # of 1 um; a failure for another reason names it
        ({"touch": GRAZE}, ""),
        ({"touch": GRAZE, "torque": {"above_limit": False, "held_at_limit": HELD}},
         "torque saturated: m1_j1 at its limit for 0.20 s from t=9.272 s while tracking "
         f"(>= 0.2 s: the arm does not follow the task); touching: {GRAZE['text']}"),
        ({"touch": GRAZE, "tracking": {"position_error_mm": {"rms": 127.0, "max": 532.0},
                                       "final_position_error_mm": 159.3}},
         "unfinished: the tcp ended 159.3 mm from the task's last pose (> 10 mm); "
         f"touching: {GRAZE['text']}"),
        ({"torque": {"above_limit": True}}, "a torque above its limit"),
        ({"torque": {"above_limit": False, "held_at_limit": HELD}},
         "torque saturated: m1_j1 at its limit for 0.20 s from t=9.272 s while tracking "
         "(>= 0.2 s: the arm does not follow the task)"),
        ({"torque": {"above_limit": False, "held_at_limit": {**HELD, "longest_s": 0.198}}}, ""),
        # a transit that strays 24.5 mm and ends on the last pose did its task
        ({"tracking": {"position_error_mm": {"rms": 3.9, "max": 24.5},
                       "final_position_error_mm": 0.004}}, ""),
        ({"tracking": {"position_error_mm": {"rms": 4.0, "max": 12.0},
                       "final_position_error_mm": 10.0}}, ""),
        ({"tracking": {"position_error_mm": {"rms": 127.0, "max": 532.0},
                       "final_position_error_mm": 437.07}},
         "unfinished: the tcp ended 437.1 mm from the task's last pose (> 10 mm)"),
        ({"tracking": {"position_error_mm": {"rms": None, "max": None},
                       "final_position_error_mm": None}}, ""),
        # the task's outcome: the object placed, the pressing (validate's bars until
        # 2026-12-15: `run --timing task` said "run ok" with a cube 68 mm / 90 deg off)
        ({"placement": {"position_error_mm": 68.29, "angle_error_deg": 90.08}},
         "object placed 68.3 mm / 90.1 deg from its target (> 10 mm / 5 deg)"),
        ({"placement": {"position_error_mm": 0.35, "angle_error_deg": 5.2}},
         "object placed 0.3 mm / 5.2 deg from its target (> 10 mm / 5 deg)"),
        ({"placement": {"position_error_mm": 9.9, "angle_error_deg": 4.9}}, ""),
        ({"pressing": {"position_error_mm": {"rms": 1.48, "max": 5.4}},
          "contact_force": {"fraction_within": 1.0, "target_n": 20.0, "tolerance_n": 5.0}},
         "pressing off its path: tcp error RMS 1.48 mm (> 1 mm)"),
        ({"pressing": {"position_error_mm": {"rms": 0.2, "max": 0.4}},
          "contact_force": {"fraction_within": 0.85, "target_n": 20.0, "tolerance_n": 5.0}},
         "pressing force within 20 +- 5 N on only 85 % of the pressing (< 90 %)"),
        ({"pressing": {"position_error_mm": {"rms": 1.0, "max": 3.0}},
          "contact_force": {"fraction_within": 0.9, "target_n": 20.0, "tolerance_n": 5.0}}, ""),
        # a fault still comes first, and the touch rides along
        ({"touch": GRAZE, "placement": {"position_error_mm": 12.0, "angle_error_deg": 0.1}},
         "object placed 12.0 mm / 0.1 deg from its target (> 10 mm / 5 deg); touching: "
         f"{GRAZE['text']}"),
    ],
)  # fmt: skip
def test_the_verdict_names_the_first_reason(entries: dict[str, Any], failure: str) -> None:
    m = _metrics(**entries)
    assert run_failure(m) == failure
    result = RunResult({"t": T}, m)
    assert result.failure == failure and result.ok is (failure == "")


def test_a_fault_comes_first_and_an_older_run_json_passes_what_it_lacks() -> None:
    m = _metrics(fault="drive fault", touch={"ticks": 3, "text": "x"},
                 torque={"above_limit": True})  # fmt: skip
    assert run_failure(m) == "drive fault"
    old = {"fault": "", "torque": {"above_limit": False}, "collision_ticks": 0,
           "tracking": {"position_error_mm": {"rms": 0.1, "max": 0.3}}}  # fmt: skip
    assert run_failure(old) == ""
    assert pytest.approx(10e-3) == TRACKING_LIMIT


def test_the_tube_is_the_widest_axis_of_the_position_covariance() -> None:
    C = np.zeros((2, 6, 6))
    C[0, :3, :3] = np.diag([1e-6, 4e-6, 9e-6])  # sigma 3 mm along z
    C[1, :3, :3] = [[2e-6, 1e-6, 0.0], [1e-6, 2e-6, 0.0], [0.0, 0.0, 0.0]]  # 3e-6 on a diagonal
    C[:, 3:, 3:] = np.eye(3)  # orientation: not the path's
    np.testing.assert_allclose(tube_radius(C), [3e-3, np.sqrt(3e-6)], rtol=1e-12)


def test_the_path_bar_is_the_end_limit_plus_the_task_models_tube() -> None:
    err = np.full(200, 1e-3)  # (T,) [m]
    err[50] = 0.025  # 25 mm where the tube's sigma is 5 mm: bar 10 + 15 mm
    err[150] = 0.012  # 12 mm where it is 0.5 mm: bar 11.5 mm, the worst
    tube = np.full(200, 0.5e-3)
    tube[40:60] = 5e-3
    tracking = np.ones(200, dtype=bool)
    path = path_summary(T, err, tube, tracking)
    assert path["judged"] and path["sigmas"] == PATH_SIGMAS
    assert path["worst_at_s"] == pytest.approx(0.3) and path["largest_error_mm"] == 25.0
    assert path["worst_bar_mm"] == pytest.approx(TRACKING_LIMIT * 1e3 + 1.5)
    assert path["worst_ratio"] == pytest.approx(12.0 / 11.5)
    failure = run_failure({"path": path})
    assert failure == (
        "off the path: the tcp strayed 12.0 mm from its reference at t=0.300 s (> the path "
        "bar 11.5 mm there: 10 mm + 3 sigma of the task model's tube)"
    )
    tracking[150] = False  # a tick that does not track (start-up, hold) is not judged
    assert run_failure({"path": path_summary(T, err, tube, tracking)}) == ""
    assert path_summary(T, err, None, tracking) == {
        "judged": False, "why": "the trajectory has no covariance (task model tube)"
    }  # fmt: skip
    assert run_failure({"path": path_summary(T, err, None, tracking)}) == ""
    assert run_failure({}) == ""  # an older run.json without the entry


@pytest.mark.slow
def test_a_run_that_strays_from_a_path_check_refuses_fails_as_check_does() -> None:
    """The relay task (tests/fixtures/control/relay12_traj.npz) on an arm that cannot reach
    all of it: check says poses not reached; the run on the task's own timing ends within
    0.01 mm of the last pose but strays 67 mm mid-path where the path bar is 22 mm. It said
    'run ok' (only the end was barred); now it fails off the path, as check refuses it."""
    from pathlib import Path

    from flexauto.assembly.assembly import Assembly
    from flexauto.control import RunOptions, run_task

    fixture = Path(__file__).parent / "fixtures" / "control" / "relay12_traj.npz"
    arm = Assembly.from_string("base,pb145,link350,pb115,link350,pb145,pen")
    result = run_task(arm, fixture, options=RunOptions())
    m = result.metrics
    assert m["tracking"]["final_position_error_mm"] < TRACKING_LIMIT * 1e3
    assert m["path"]["judged"] and m["path"]["worst_error_mm"] > 50.0
    assert m["path"]["worst_bar_mm"] < 25.0
    assert result.failure.startswith("off the path: the tcp strayed"), result.failure
