"""RunResult.save: ``log.npz`` and a strict-JSON ``run.json``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from flexauto.control.result import RunResult
from flexauto.errors import ControlError
from flexauto.files import parse_json


def test_run_json_of_a_failed_run_is_strict_json(tmp_path: Path) -> None:
    # A run stopped by a guard before any tracking sample has NaN errors, and a drive
    # without a torque limit an infinite one: run.json held the NaN / Infinity literals.
    metrics = {"sequence": "base,J2,J1,pen", "fault": "velocity guard",
               "tracking": {"rms": float("nan"), "max": np.float64("nan")},
               "torque": {"limit": np.array([1000.0, np.inf]), "above_limit": False},
               "collision_ticks": 0, "ticks": np.int64(7)}  # fmt: skip
    result = RunResult({"t": np.zeros(3)}, metrics)
    result.save(tmp_path)
    text = (tmp_path / "run.json").read_text()
    doc = parse_json(text, "run.json", ControlError)  # refuses NaN / Infinity
    assert doc["tracking"] == {"rms": None, "max": None}
    assert doc["torque"]["limit"] == [1000.0, None] and doc["ticks"] == 7
    assert json.loads(text) == doc and text.endswith("}\n")
    with np.load(tmp_path / "log.npz") as log:
        assert log["t"].shape == (3,)
