"""tools/tracking_phases.py: the parts of a run's task and their errors, from a run folder."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

TOOL = Path(__file__).resolve().parents[1] / "tools" / "tracking_phases.py"


def _run_dir(tmp_path: Path) -> Path:
    """A 2 s task: 0.5 s free, 0.1 s fade in, 1 s pressing, 0.1 s fade out, 0.3 s free, then
    0.2 s hold; the error is 1 mm while pressing and 0 elsewhere; one clipped tick."""
    n_task, n_hold = 1000, 100
    w = np.zeros(n_task)
    w[250:300] = np.linspace(0.02, 0.98, 50)
    w[300:800] = 1.0
    w[800:850] = np.linspace(0.98, 0.02, 50)
    contact = np.concatenate([w, np.zeros(n_hold)])
    T = n_task + n_hold
    ref = np.zeros((T, 3))
    tcp = np.zeros((T, 3))
    tcp[300:800, 0] = 1e-3
    tau = np.zeros((T, 2))
    tau[400, 1] = 5.0  # at its limit
    log = {
        "t": np.arange(T) * 0.002, "ref_index": np.arange(T), "contact": contact,
        "phase": np.where(np.arange(T) < n_task, 2, 3), "tcp_position": tcp,
        "ref_position": ref, "tau": tau, "force": 20.0 * contact,
    }  # fmt: skip
    np.savez(tmp_path / "log.npz", **log)
    run = {"task_duration_s": 2.0, "torque": {"limit_nm": [3.0, 5.0]}}
    (tmp_path / "run.json").write_text(json.dumps(run))
    return tmp_path


def test_the_parts_of_the_task_and_their_errors(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, str(TOOL), str(_run_dir(tmp_path)), "--bin", "0.5"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    lines = {ln.split("  ")[1].strip(): ln for ln in out.splitlines()[1:9]}
    assert "RMS 1.000 mm" in lines["contact, rest"] and "1 ticks" in lines["contact, rest"]
    assert "RMS 1.000 mm" in lines["contact, first 0.2 s"]
    for name in ("free before contact", "fade in", "fade out", "free after contact", "hold"):
        assert "RMS 0.000 mm" in lines[name] and "0 ticks" in lines[name], lines[name]
    assert "0.100 s" in lines["fade in"] and "0.200 s" in lines["hold"]
    assert "whole task" in out and "force mean" in out
