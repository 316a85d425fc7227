"""Generalization to situations nobody showed, on the generated task family (issue 10).

Six demonstrations of each task shape with frames moving and turning independently (up to
60 deg about the vertical, 10 deg about the horizontal axes, 1 mm / 1 deg noise); the model is
asked for new situations from the same distribution and compared with the motion that
generated them. The issue's thresholds: start and end within 5 mm / 3 deg, whole-path RMS
within 5 mm, the 2σ tube holding 90-99 % of held-out demonstrations' points. Figures over more
seeds: ``python tools/measure_family.py`` (table in flexauto/pbd/context.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from flexauto.demos import DemoSet
from flexauto.demos.taskfamily import SHAPES, TaskFamily
from flexauto.errors import DemoError
from flexauto.geometry import SE3
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.model import TaskModel
from flexauto.pbd.selection import one_way_distances
from flexauto.pbd.validation import tube_fraction

N_DEMOS, N_CONTEXTS = 6, 8
SHRINK = CovarianceEstimator()  # the default of TaskModel.fit


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(2 * np.arccos(np.clip(abs(np.dot(a, b)), 0.0, 1.0))))


def _errors(fam: TaskFamily, model: TaskModel, rng: np.random.Generator) -> dict[str, float]:
    """Worst start/end [mm, deg], median fixed-part path RMS [mm], median and worst full path
    RMS [mm] over the situations."""
    s = np.linspace(0.0, 1.0, 400)
    ends, angles, fixed, full = [], [], [], []
    for _ in range(N_CONTEXTS):
        frames = fam.context(rng)
        gt = fam.ground_truth(frames)(s)
        traj = model.reproduce(frames, samples=300)
        for i, j in ((0, 0), (-1, -1)):
            ends.append(np.linalg.norm(traj.position[i] - gt["position"][j]))
            angles.append(_angle(traj.quaternion[i], gt["quaternion"][j]))
        d = one_way_distances(gt["position"], traj.position)
        fixed.append(np.sqrt(np.mean(d[fam.fixed(s)] ** 2)))
        full.append(np.sqrt(np.mean(d**2)))
    return {
        "end_mm": 1e3 * max(ends),
        "end_deg": max(angles),
        "fixed_mm": 1e3 * float(np.median(fixed)),
        "path_mm": 1e3 * float(np.median(full)),
        "worst_path_mm": 1e3 * max(full),
    }


_TASKS: dict[str, tuple[TaskFamily, DemoSet, np.random.Generator]] = {}


def _task(shape: str, tmp: pytest.TempPathFactory):
    """Six demonstrations of ``shape`` (made once per test session and worker)."""
    if shape not in _TASKS:
        fam = TaskFamily(shape)
        rng = np.random.default_rng(SHAPES.index(shape))
        folder = tmp.mktemp(shape)
        fam.write_demos(folder, N_DEMOS, rng)
        _TASKS[shape] = (fam, DemoSet.from_folder(folder), rng)
    return _TASKS[shape]


@pytest.fixture(params=SHAPES)
def task(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    return _task(request.param, tmp_path_factory)


def test_new_situations_within_5_mm_and_3_deg(task) -> None:
    """The default model (shrinkage, each frame conditioned on the others): the issue's
    thresholds on the whole path, not only on its frame-fixed parts, in every situation (the
    worst of 8; over 15 seeds x 8 situations the worst is 3.1 mm, tools/measure_family.py)."""
    fam, demos, rng = task
    model = TaskModel.fit(demos, components=16)
    assert model.context is not None and model.report["context"] is True
    e = _errors(fam, model, rng)
    print(fam.shape, {k: round(v, 2) for k, v in e.items()})
    assert e["end_mm"] <= 5.0 and e["end_deg"] <= 3.0, e
    assert e["fixed_mm"] <= 5.0, e  # the frame-fixed parts of the motion
    assert e["worst_path_mm"] <= 5.0, e  # the whole path, free moves between frames included


def test_standard_tp_gmm_misses_the_same_situations(task) -> None:
    """The failures of issue 10, reproduced with the product of independently estimated frame
    Gaussians: plain EM reads unexplored directions as invariances (start/end), and even with
    shrinkage the free move between two frames bends (each frame's mean there averages over
    demonstrations in which the other frame sat elsewhere)."""
    fam, demos, rng = task
    plain = TaskModel.fit(demos, components=16, estimator=CovarianceEstimator.full(), context=False)
    assert plain.context is None
    assert _errors(fam, plain, rng)["end_mm"] > 15.0
    shrink = TaskModel.fit(demos, components=16, context=False)
    e = _errors(fam, shrink, rng)
    print(fam.shape, "without context", {k: round(v, 2) for k, v in e.items()})
    assert e["end_mm"] <= 5.0 and e["path_mm"] > 5.0, e


def test_tube_is_calibrated_on_new_demonstrations(
    tmp_path: Path, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """Calibrated on the left-out demonstrations (flexauto/pbd/model.py TaskModel.validate),
    checked on 24 demonstrations per shape made afterwards in new situations (about 4,800
    points each; 8 would scatter by about +-3 %, as much as the band's half width).

    The issue's band, 90-99 %, is asserted on the four tasks' points together (95.9 %): one
    task's share is a property of that task's six demonstrations, and over the family's 36
    tasks (48 new demonstrations each, tools/measure_family.py --tube, table in
    flexauto/pbd/validation.py) 35 are inside and the range is 90.6-99.5 %, so each task is
    held to that range widened by this test's measurement noise (+-1 % with 24), 89-99.6 %.
    This test's press task sits near the top: 98.7 % of these 24, 98.8 % of 192 new
    demonstrations (reach 95.4, arc 97.6, place 94.5 %).
    """
    points, inside = 0, 0.0
    for shape in SHAPES:
        fam, demos, _ = _task(shape, tmp_path_factory)
        model = TaskModel.fit(demos, components="auto").validate(demos)
        assert len(model.report["heldout"]) == N_DEMOS and 0.05 < model.tube_scale < 20.0
        assert max(max(h["start_mm"], h["end_mm"]) for h in model.report["heldout"]) < 5.0
        assert 0.5 < model.report["tube_calibrated"] < 1.0
        assert not any("tube is calibrated on models" in n for n in model.notes)
        folder = tmp_path / shape
        rng = np.random.default_rng(1000 + SHAPES.index(shape))
        fam.write_demos(folder, 24, rng, prefix="new")
        fresh = DemoSet.from_folder(folder)
        n = sum(d.s.size for d in fresh.demos)
        k = sum(
            d.s.size * tube_fraction(model.reproduce(d.frames, samples=300), d.position)
            for d in fresh.demos
        )
        print(f"{fam.shape}: K={model.n_components}, tube scale {model.tube_scale:.3f}, "
              f"held-out {model.report['tube']:.3f} as estimated, "
              f"{model.report['tube_calibrated']:.3f} calibrated; new demonstrations: "
              f"{k / n:.3f} of {n} points")  # fmt: skip
        assert 0.89 <= k / n <= 0.996, (shape, k / n)
        points, inside = points + n, inside + k
    print(f"all four: {inside / points:.3f} of {points} points")
    assert 0.90 <= inside / points <= 0.99


def test_few_demonstrations_say_the_tube_is_not_calibrated(tmp_path: Path) -> None:
    """With 4 demonstrations the folds (3 each) cannot calibrate the tube: the model says so."""
    fam = TaskFamily("reach")
    fam.write_demos(tmp_path, 4, np.random.default_rng(2))
    demos = DemoSet.from_folder(tmp_path)
    model = TaskModel.fit(demos, components=4).validate(demos)
    assert any(
        "with 4 demonstrations the tube is calibrated on models fitted on 3" in n
        and "show the task at least 5 times" in n
        for n in model.notes
    ), model.notes


def test_family_draws_and_errors(tmp_path: Path) -> None:
    fam = TaskFamily("place")
    assert fam.frame_names == ("A", "B", "C") and "place" in repr(fam)
    rng = np.random.default_rng(5)
    ctx = [fam.context(rng) for _ in range(200)]
    yaw = [np.degrees(np.arctan2(c["B"].rotation[1, 0], c["B"].rotation[0, 0])) for c in ctx]
    assert 55 < max(yaw) <= 60.5 and -60.5 <= min(yaw) < -55
    gt = fam.ground_truth(ctx[0])(np.array([0.0, 0.6, 1.0]))
    start = ctx[0]["A"].apply(np.array([0.05, 0.0, 0.02]))
    assert np.allclose(gt["position"][0], start) and gt["grip"].tolist() == [0.0, 1.0, 0.0]
    assert np.allclose(np.linalg.norm(gt["quaternion"], axis=1), 1.0)
    assert fam.fixed(np.array([0.1, 0.3, 0.9])).tolist() == [True, False, True]
    frames = fam.write_demos(tmp_path, 2, rng)
    assert len(DemoSet.from_folder(tmp_path)) == 2 and set(frames[0]) == {"A", "B", "C"}
    with pytest.raises(DemoError, match="task shape 'wave' is unknown"):
        TaskFamily("wave")


def test_em_cap_and_unexplored_directions_are_said(tmp_path: Path) -> None:
    """Frames that only slide along one axis: the model says which directions to show."""
    fam = TaskFamily("reach", offset=(0.05, 0.0, 0.0), yaw=0.0, tilt=0.0)
    fam.write_demos(tmp_path, 4, np.random.default_rng(3))
    demos = DemoSet.from_folder(tmp_path)
    model = TaskModel.fit(demos, components=6, max_iter=3, estimator=SHRINK)
    assert not model.gmm.converged and model.gmm.n_iter == 3
    notes = " | ".join(model.notes)
    assert "EM stopped at its iteration cap (3 iterations)" in notes
    assert (
        "frame B moved relative to frame A in only 1 of 6 directions (1 of 3 shifts, 0 of 3 "
        in notes
    )
    assert "show the task again with B shifted along" in notes and "B turned about" in notes
    full = TaskFamily("reach")
    folder = tmp_path / "full"
    full.write_demos(folder, 8, np.random.default_rng(4))
    assert not any(
        "moved relative" in n
        for n in TaskModel.fit(DemoSet.from_folder(folder), components=4).notes
    )


def test_turning_b_leaves_the_start_fixed_to_a(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Issue 10: turning frame B by 20 deg about its origin moved the A-fixed start by 47 mm."""
    fam, demos, rng = _task("reach", tmp_path_factory)
    model = TaskModel.fit(demos, components=16, estimator=SHRINK)
    frames = fam.context(rng)
    turn = SE3(Rotation.from_euler("z", np.deg2rad(20.0)).as_matrix(), np.zeros(3))
    b = frames["B"]
    turned = dict(frames, B=SE3(b.rotation @ turn.rotation, b.translation))
    p0 = model.reproduce(frames, samples=50).position
    p1 = model.reproduce(turned, samples=50).position
    assert np.linalg.norm(p1[0] - p0[0]) < 0.002  # the start follows A only
    gt = fam.ground_truth(turned)(np.array([1.0]))["position"][0]
    assert np.linalg.norm(p1[-1] - gt) < 0.005  # the end follows B
