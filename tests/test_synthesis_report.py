"""synthesis.json, report.md and funnel.png say alike how many the closed loop ran
(flexauto/synthesis/report.py)."""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Any

import numpy as np

from flexauto.synthesis.funnel_png import FunnelFigure, png
from flexauto.synthesis.report import funnel_inputs, report_markdown, result_json
from flexauto.synthesis.result import FunnelRow, SynthesisResult

WHY = "ranked below the best, which tracks"
ROWS = [
    FunnelRow("rules", 100, 97, 3),
    FunnelRow("dynamics", 3, 0, 3),
    FunnelRow("closed loop", 1, 0, 1, not_run=2, not_run_reason=WHY),
]
TASK: Any = SimpleNamespace(name="t", source="t.npz", required_dof=6, sample_indices=np.arange(4))
KIT: Any = SimpleNamespace(name="kit", end_effector="pen")


def _result(rows: list[FunnelRow]) -> SynthesisResult:
    return SynthesisResult(
        raw_orderings=100, candidates=3, funnel=rows, eliminated={},
        eliminated_truncated=False, ranking=[], objective="time",
    )  # fmt: skip


def test_the_closed_loop_row_says_how_many_ran_in_every_output() -> None:
    result = _result(ROWS)
    doc = json.loads(json.dumps(result_json(result, TASK, KIT)))
    assert doc["funnel"][-1] == {
        "stage": "closed loop", "entered": 1, "eliminated": 0, "survived": 1,
        "not_run": 2, "not_run_reason": WHY,
    }  # fmt: skip
    # the other rows keep their four keys, and every row reads back as the FunnelRow it was
    assert [set(f) for f in doc["funnel"][:-1]] == [{"stage", "entered", "eliminated",
                                                     "survived"}] * 2  # fmt: skip
    assert [FunnelRow(**f) for f in doc["funnel"]] == ROWS
    report = report_markdown(result, TASK, KIT)
    assert "| closed loop | 1 | 0 | 1 |\n" in report
    assert f"closed loop: ran 1 of the 3 that reached it; 2 not run: {WHY}." in report
    figure = funnel_inputs(result)
    assert figure.left == (100, 3, 3, 1)
    assert figure.remarks == ("", "", "", f" (ran 1; 2 not run: {WHY})")
    assert png(figure) != png(figure._replace(remarks=()))


def test_a_funnel_where_every_stage_ran_all_has_no_remarks() -> None:
    rows = [*ROWS[:2], FunnelRow("closed loop", 3, 1, 2)]
    result = _result(rows)
    assert [set(f) for f in result_json(result, TASK, KIT)["funnel"]] == [
        {"stage", "entered", "eliminated", "survived"}
    ] * 3
    assert "not run" not in report_markdown(result, TASK, KIT)
    figure = funnel_inputs(result)
    assert figure.remarks == () and figure == FunnelFigure.of(rows, result.search)
