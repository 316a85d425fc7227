"""The controller's fed-forward wrench table, built stacked, equals the row-by-row loop it
replaced (``quat_to_matrix`` of each reference quaternion, ``R @ w``) bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import SceneSetup
from flexauto.control import Controller, ControlModel, Gains, TaskReference
from flexauto.control.reference import load_traj
from flexauto.geometry import quat_to_matrix

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


def plain_table(ref: TaskReference, wrench: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """The loop the controller ran before: one rotation matrix per contact row."""
    table = np.full((len(ref), 6), np.nan)
    for k in np.flatnonzero(weight != 0.0):
        R = quat_to_matrix(ref.quat[k])
        w = wrench * float(weight[k])
        table[k, :3] = R @ w[:3]
        table[k, 3:] = R @ w[3:]
    return table


@pytest.fixture(scope="module")
def arm() -> ControlModel:
    return ControlModel.from_assembly(Assembly.from_string(SEQ), SceneSetup.load("door").base_pose)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wrench_table_equals_the_row_loop(arm: ControlModel, seed: int) -> None:
    """Random contact weights (a third of them zero) and a random wrench on the door's
    reference, whose quaternions turn through the task."""
    rng = np.random.default_rng(seed)
    data = load_traj(FIX / "door_traj.npz")
    n = data["t"].size
    weight = rng.uniform(0.0, 1.5, n) * (rng.uniform(size=n) > 1 / 3)
    ref = TaskReference.from_arrays(
        data["t"], data["position"], data["quaternion"], 0.002, {"contact": weight}
    )
    wrench = rng.normal(0.0, 20.0, 6)
    ctl = Controller(arm, ref, Gains(), wrench)
    table = ctl._wrench_table()
    expected = plain_table(ref, wrench, np.asarray(ref.signals["contact"]))
    assert table is not None
    assert np.isnan(expected[:, 0]).any() and np.isfinite(expected[:, 0]).any()
    assert np.array_equal(table, expected, equal_nan=True)


def test_no_table_without_contact_or_feedforward(arm: ControlModel) -> None:
    data = load_traj(FIX / "door_traj.npz")
    ref = TaskReference.from_arrays(data["t"], data["position"], data["quaternion"], 0.002)
    assert Controller(arm, ref, Gains(), np.ones(6))._wrench_table() is None
    weighted = TaskReference.from_arrays(
        data["t"], data["position"], data["quaternion"], 0.002, {"contact": np.ones(data["t"].size)}
    )
    off = Gains(contact_feedforward=False)
    assert Controller(arm, weighted, off, np.ones(6))._wrench_table() is None
    assert Controller(arm, weighted, Gains())._wrench_table() is None  # no wrench
