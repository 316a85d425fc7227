"""The demo's report.md: runs as a table of run.json's figures, pictures that exist."""

from __future__ import annotations

from pathlib import Path

from flexauto.cli.demo_report import demo_report, run_table
from flexauto.pipeline.chain import SceneOutcome

_DOOR = {
    "tracking": {"position_error_mm": {"rms": 0.1875, "max": 0.3461},
                 "orientation_error_deg": {"rms": 0.0637}},
    "pressing": {"position_error_mm": {"rms": 0.2155}},
    "contact_force": {"target_n": 20.0, "tolerance_n": 5.0, "mean_n": 20.51, "min_n": 18.54,
                      "max_n": 22.15, "fraction_within": 1.0},
    "fault": "", "failure": "", "task_duration_s": 4.606, "real_time_factor": 23.04,
    "torque_above_limit": False,
}  # fmt: skip


def test_a_run_row_holds_its_figures() -> None:
    head, sep, row = run_table({"shipped": _DOOR})
    assert head.count("|") == sep.count("|") == row.count("|") == 10
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells == ["`shipped`", "ok", "4.61", "0.188 / 0.346", "0.064", "0.215",
                     "20.5 (18.5-22.1); 100 % within 20 ± 5", "-", "23.0x"]  # fmt: skip


def test_a_failed_run_says_why_and_keeps_the_table_whole() -> None:
    placed = {**_DOOR, "pressing": {}, "contact_force": None, "real_time_factor": None,
              "failure": "object placed 68.3 mm | 90.1 deg from its target",
              "placement": {"position_error_mm": 68.29, "angle_error_deg": 90.08}}  # fmt: skip
    _, _, row = run_table({"new_1": placed})
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert len(cells) == 9
    assert cells[1] == "FAILED: object placed 68.3 mm / 90.1 deg from its target"
    assert cells[5:] == ["-", "-", "68.29 / 90.08", "-"]
    assert run_table({}) == []


def test_report_shows_only_pictures_that_exist(tmp_path: Path) -> None:
    (tmp_path / "door" / "run").mkdir(parents=True)
    (tmp_path / "door" / "model.png").write_bytes(b"png")
    (tmp_path / "door" / "run" / "tracking.png").write_bytes(b"png")
    o = SceneOutcome("door", 3, 16, 1.0, [83, 1], "base,pen", 4.61, runs={"shipped": _DOOR})
    report = demo_report([o], 10.5, tmp_path)
    assert "![task model](door/model.png)" in report
    assert "![tracking](door/run/tracking.png)" in report
    assert "traj.png" not in report and "funnel.png" not in report
    assert '{"tracking"' not in report and "| `shipped` | ok | 4.61 |" in report
