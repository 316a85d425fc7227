"""Task model on the shipped scenes: accuracy targets of issue 3, sign invariance, save/load."""

from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from flexauto.demos import DemoSet, read_csv, read_frames_json, write_csv
from flexauto.errors import PbdError
from flexauto.geometry import SE3
from flexauto.pbd import TaskModel, TaskTrajectory

SCENES = Path(__file__).resolve().parents[1] / "scenes"
DOOR, PP = SCENES / "door", SCENES / "pick_place"


def path_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance [m] of each point ``(T, 3)`` to a polyline ``(M, 3)``, and the nearest index."""
    a, ab = polyline[:-1], np.diff(polyline, axis=0)
    u = np.clip(np.einsum("tmi,mi->tm", points[:, None] - a, ab) / np.sum(ab * ab, 1), 0, 1)
    d = np.linalg.norm(a + u[..., None] * ab - points[:, None], axis=2)  # (T, M-1)
    return d.min(axis=1), d.argmin(axis=1)


def tool_axis(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()[:, :, 2]


@pytest.fixture(scope="module")
def door_model() -> TaskModel:
    return TaskModel.fit(DemoSet.from_folder(DOOR / "demos"), components=12)


@pytest.fixture(scope="module")
def ground_truth() -> dict[str, np.ndarray]:
    with np.load(DOOR / "ground_truth.npz") as z:
        return {k: z[k] for k in z.files}


def test_door_shipped_pose_within_2mm_rms(door_model: TaskModel, ground_truth) -> None:
    traj = door_model.reproduce(DOOR / "frames.json", samples=200)
    d, idx = path_distance(traj.position, ground_truth["position"])
    assert np.sqrt(np.mean(d**2)) < 0.002
    ang = np.degrees(
        np.arccos(
            np.clip(
                np.sum(tool_axis(traj.quaternion) * tool_axis(ground_truth["quaternion"][idx]), 1),
                -1,
                1,
            )
        )
    )
    assert np.sqrt(np.mean(ang**2)) < 3.0  # the pen axis follows the surface normal
    assert traj.t[0] == 0 and np.isclose(traj.t[-1], door_model.duration)


def test_door_moved_rigidly(door_model: TaskModel, ground_truth) -> None:
    door = read_frames_json(DOOR / "frames.json")["door"]
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    move = SE3(
        Rotation.from_rotvec(np.deg2rad(20) * axis).as_matrix(), 0.2 * np.array([0.6, 0.8, 0])
    )
    traj = door_model.reproduce({"door": move @ door}, samples=200)
    d, _ = path_distance(traj.position, move.apply(ground_truth["position"]))
    assert np.sqrt(np.mean(d**2)) < 0.002
    ref = door_model.reproduce({"door": door}, samples=200)
    assert np.allclose(traj.position, move.apply(ref.position), atol=1e-9)


def _event_targets(frames: dict[str, SE3]) -> list[tuple[str, SE3]]:
    task = tomllib.loads((PP / "task.toml").read_text())["task"]
    return [
        (e["grip"], frames[e["frame"]] @ SE3.from_pos_quat(e["tcp_position"], e["tcp_quaternion"]))
        for e in task["events"]
    ]


@pytest.mark.parametrize("left_out", [f"pp_{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)])
def test_pick_place_leave_one_out(tmp_path: Path, left_out: str) -> None:
    for p in (PP / "demos").iterdir():
        if not p.name.startswith(left_out + "."):
            shutil.copy(p, tmp_path)
    model = TaskModel.fit(DemoSet.from_folder(tmp_path), components=12)
    assert model.frame_names == ("pick", "place") and len(model.demo_names) == 8
    frames = read_frames_json(PP / "demos" / f"{left_out}.frames.json")
    traj = model.reproduce(frames, samples=400)
    g = traj.extras["grip"]
    crossing = {
        "rise": np.flatnonzero((g[:-1] < 0.5) & (g[1:] >= 0.5)),
        "fall": np.flatnonzero((g[:-1] >= 0.5) & (g[1:] < 0.5)),
    }
    for kind, target in _event_targets(frames):
        assert crossing[kind].size == 1, f"grip should {kind} once"
        k = crossing[kind][0]
        assert np.linalg.norm(traj.position[k] - target.translation) < 0.005
        cos = abs(float(traj.quaternion[k] @ target.quaternion))
        assert np.degrees(2 * np.arccos(min(cos, 1.0))) < 3.0


def _negate_frames(src: Path, dst: Path) -> None:
    doc = json.loads(src.read_text())
    for f in doc["frames"].values():
        f["quaternion"] = [-v for v in f["quaternion"]]
    dst.write_text(json.dumps(doc))


def test_sign_flips_change_nothing(tmp_path: Path) -> None:
    """Flip the sign of random input quaternions (samples and frames): the same result."""
    rng = np.random.default_rng(7)
    plain, flipped = tmp_path / "plain", tmp_path / "flipped"
    for p in sorted((PP / "demos").glob("*.csv"))[:5]:
        header, data = read_csv(p)
        qi = [header.index(c) for c in ("qw", "qx", "qy", "qz")]
        write_csv(plain / p.name, {h: data[:, i] for i, h in enumerate(header)})
        data[rng.random(data.shape[0]) < 0.4, qi[0] : qi[-1] + 1] *= -1.0
        write_csv(flipped / p.name, {h: data[:, i] for i, h in enumerate(header)})
        fj = p.with_name(p.stem + ".frames.json")
        shutil.copy(fj, plain)
        if rng.random() < 0.5:
            _negate_frames(fj, flipped / fj.name)
        else:
            shutil.copy(fj, flipped)
    _negate_frames(PP / "frames.json", tmp_path / "neg.json")
    a = TaskModel.fit(DemoSet.from_folder(plain), components=6).reproduce(PP / "frames.json")
    b = TaskModel.fit(DemoSet.from_folder(flipped), components=6).reproduce(tmp_path / "neg.json")
    for key in ("position", "quaternion", "covariance"):
        assert np.allclose(getattr(a, key), getattr(b, key), atol=1e-9, rtol=0)
    assert np.allclose(a.extras["grip"], b.extras["grip"], atol=1e-9, rtol=0)


def test_save_load_and_errors(door_model: TaskModel, tmp_path: Path) -> None:
    path = door_model.save(tmp_path / "m.npz")
    back = TaskModel.load(path)
    assert back.frame_names == door_model.frame_names and back.duration == door_model.duration
    a = door_model.reproduce(DOOR / "frames.json", samples=50, duration=5.0)
    b = back.reproduce(DOOR / "frames.json", samples=50, duration=5.0)
    assert np.array_equal(a.position, b.position) and np.isclose(b.t[-1], 5.0)
    assert "TaskModel(components=12, frames=['door']" in repr(back)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(PbdError, match=r"bad\.npz: not a flexauto task model"):
        TaskModel.load(tmp_path / "bad.npz")
    with pytest.raises(PbdError, match=r"missing \[\], unknown \['pick'\]|missing \['door'\]"):
        door_model.reproduce({"pick": SE3.identity()})
    with pytest.raises(PbdError, match="samples=1"):
        door_model.reproduce(DOOR / "frames.json", samples=1)
    with pytest.raises(PbdError, match="duration=-1"):
        door_model.reproduce(DOOR / "frames.json", duration=-1)
    with pytest.raises(PbdError, match="components must be a positive integer or 'auto'"):
        TaskModel.fit(DemoSet.from_folder(DOOR / "demos"), components="many")


def test_importance_and_covariance(door_model: TaskModel) -> None:
    imp = door_model.importance()
    assert imp.shape == (12, 1) and np.allclose(imp, 1.0)
    traj = door_model.reproduce(DOOR / "frames.json")
    assert isinstance(traj, TaskTrajectory)
    assert np.all(np.linalg.eigvalsh(traj.covariance) > 0)
    assert np.allclose(np.linalg.norm(traj.quaternion, axis=1), 1)
    assert np.all(np.sum(traj.quaternion[1:] * traj.quaternion[:-1], axis=1) > 0)


def test_validate_reuses_the_selections_fold_fits(monkeypatch: pytest.MonkeyPatch) -> None:
    """The held-out selection fitted the chosen count without each of its folds; validate
    leaves out the same (thinned) sets and takes those fits: the same report as fitting them
    again, and no fit at all when every demonstration was a fold (3 door demonstrations)."""
    import dataclasses

    demos = DemoSet.from_folder(DOOR / "demos")
    model = TaskModel.fit(demos)
    assert len(model.heldout_fits) == 3
    again = dataclasses.replace(model, heldout_fits={}).validate(demos)  # fits every fold
    calls: list[int] = []
    fit_k = TaskModel._fit_k.__func__  # type: ignore[attr-defined]

    def counted(cls, *args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        return fit_k(cls, *args, **kwargs)

    monkeypatch.setattr(TaskModel, "_fit_k", classmethod(counted))
    reused = model.validate(demos)
    assert calls == []
    assert json.dumps(reused.report) == json.dumps(again.report)
    last = dataclasses.replace(demos.demos[2], position=demos.demos[2].position + 1e-6)
    moved = dataclasses.replace(demos, demos=(*demos.demos[:2], last))
    model.validate(moved)  # the two folds that fit on the moved demonstration: fitted again
    assert len(calls) == 2  # (leaving the moved one out gives the selection's set: reused)


def test_tube_share_is_measured_on_points_it_was_not_calibrated_on() -> None:
    """TaskModel.validate's ``tube_calibrated``: each left-out demonstration is judged by the
    scale the other demonstrations calibrate. Two folds, one tight and one wide: each is
    judged by the other's scale, so the tight one is all inside and the wide one all outside
    (measured on the points it was calibrated on, the share would read about 90 %)."""
    from flexauto.pbd.model import _cross_fitted_share, _tube_scale
    from flexauto.pbd.validation import CALIBRATION_LEVEL, CENTRAL_QUANTILE, TUBE_QUANTILE

    rng = np.random.default_rng(0)
    chi2 = np.sum(rng.standard_normal((20000, 3)) ** 2, axis=1)
    tight, wide = 0.01 * chi2[:10000], 100.0 * chi2[10000:]
    expected = np.quantile(chi2, CALIBRATION_LEVEL) / CENTRAL_QUANTILE
    assert _tube_scale([chi2]) == pytest.approx(expected)
    assert _cross_fitted_share([tight, wide]) == pytest.approx(0.5, abs=1e-3)
    same = [chi2[i::4] for i in range(4)]  # four folds from one spread: ~95.45 % inside
    assert _cross_fitted_share(same) == pytest.approx(0.9545, abs=0.01)
    pooled = np.concatenate([tight, wide])
    assert np.mean(pooled <= TUBE_QUANTILE * _tube_scale([tight, wide])) > 0.7
