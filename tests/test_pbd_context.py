"""Each frame's local motion conditioned on the other frames (flexauto/pbd/context.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from flexauto.demos import DemoSet
from flexauto.demos.taskfamily import TaskFamily
from flexauto.errors import PbdError
from flexauto.geometry import qmul
from flexauto.pbd import context
from flexauto.pbd.context import GRID, RADIUS, FrameContext, anchors, tool_vectors
from flexauto.pbd.frames import TaskFrame, frames_from_poses
from flexauto.pbd.model import TaskModel


def _frame(rng: np.random.Generator) -> TaskFrame:
    rot = Rotation.from_euler("xyz", rng.uniform(-1, 1, 3) * [0.2, 0.2, 1.0])
    q = rot.as_quat()[[3, 0, 1, 2]]
    return TaskFrame(rot.as_matrix(), rng.uniform(-0.1, 0.1, 3) + np.array([0.5, 0.0, 0.2]), q)


def _local(frame: TaskFrame, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """World poses ``(T, 3)``, ``(T, 4)`` seen from ``frame`` as ``(T, 7)``."""
    p = (pos - frame.b) @ frame.A
    q = qmul(np.array([frame.quaternion[0], *-frame.quaternion[1:]]), quat)
    return np.hstack([p, q])


def test_anchors_are_the_other_frames_origins_and_axis_tips() -> None:
    rng = np.random.default_rng(0)
    a, b = _frame(rng), _frame(rng)
    c = anchors([a, b], 0)
    assert c.shape == (3, 4)
    assert np.allclose(a.A @ c[:, 0] + a.b, b.b)
    assert np.allclose(a.A @ c[:, 1:], RADIUS * b.A)
    assert anchors([a], 0).shape == (3, 0)
    x = np.array([[0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0]])
    v = tool_vectors(x)
    assert np.allclose(v[0, 0], [0.1, 0.2, 0.3]) and np.allclose(v[0, 1:], RADIUS * np.eye(3))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_a_pose_fixed_to_b_is_predicted_from_a(seed: int) -> None:
    """Invariant: a motion rigidly attached to frame B, seen from frame A, is linear in B's
    origin and axes seen from A, so A's conditioned mean follows a new B exactly (noise-free)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, 40)
    local_b = np.column_stack([0.05 * np.cos(3 * s), 0.05 * np.sin(3 * s), 0.1 * s])  # in B
    q_b = Rotation.from_euler("z", s[:, None]).as_quat()[:, [3, 0, 1, 2]]
    demos = [(_frame(rng), _frame(rng)) for _ in range(8)]
    data = [[], []]
    for fa, fb in demos:
        pos = local_b @ fb.A.T + fb.b
        quat = qmul(fb.quaternion, q_b)
        for j, f in enumerate((fa, fb)):
            data[j].append(np.column_stack([s, _local(f, pos, quat)]))
    X = np.stack([np.concatenate(d) for d in data])  # (2, N, 8)
    ids = np.repeat(np.arange(len(demos)), s.size)
    mean = X.reshape(2, len(demos), s.size, 8).mean(axis=1)[..., 1:]  # stands in for GMR
    mean[..., 3:7] /= np.linalg.norm(mean[..., 3:7], axis=-1, keepdims=True)
    grid = np.linspace(0.0, 1.0, 101)
    at_grid = np.stack([[np.interp(grid, s, c) for c in m.T] for m in mean]).transpose(0, 2, 1)
    ctx = FrameContext.fit(X, ids, [list(d) for d in demos], at_grid)
    assert ctx is not None and repr(ctx) == "FrameContext(frames=2, phases=101, anchors=4)"
    fa, fb = _frame(rng), _frame(rng)  # a new situation
    truth = _local(fa, local_b @ fb.A.T + fb.b, qmul(fb.quaternion, q_b))
    eye = np.broadcast_to(np.eye(6), (s.size, 6, 6))
    mu, sig = ctx.condition([fa, fb], 0, s, mean[0], eye)
    assert np.abs(mu[:, :3] - truth[:, :3]).max() < 2e-3  # from several cm off
    assert np.abs(np.abs(np.sum(mu[:, 3:7] * truth[:, 3:7], axis=1)) - 1).max() < 1e-4
    assert ctx.explained[0, :, 0].min() > 0.99  # B explains A's whole spread
    assert np.all(sig[:, :3, :3] <= np.eye(3) + 1e-12)  # the covariance shrinks, never grows


def test_nothing_to_condition_on() -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(size=(1, 30, 8))
    assert FrameContext.fit(X, np.repeat(np.arange(3), 10), [[_frame(rng)]] * 3) is None
    X2 = rng.normal(size=(2, 20, 8))
    two = [[_frame(rng), _frame(rng)]] * 2
    assert FrameContext.fit(X2, np.repeat(np.arange(2), 10), two) is None  # nobody to leave out


def test_remembered_estimate_gives_the_same_context(reach, monkeypatch) -> None:
    """The data-only part is remembered (context._MEMO): a second fit on the same data, with
    another GMR mean, is the fresh fit's arrays bit for bit, with only the offset moved;
    editing one context's arrays leaves the remembered estimate alone; other data or another
    setting of the module is estimated afresh."""
    _, demos, model = reach
    X, frames = model.data, [frames_from_poses(d.frames, demos.frame_names) for d in demos.demos]
    ids = np.repeat(np.arange(len(demos)), X.shape[1] // len(demos))
    gmr = model.gmm.regress(np.linspace(0.0, 1.0, GRID))[0]
    context._MEMO.clear()
    fresh = FrameContext.fit(X, ids, frames, gmr)
    assert fresh is not None and len(context._MEMO) == 1
    fresh.gains[:] = 0.0  # a caller's edit
    again = FrameContext.fit(X, ids, frames, gmr)
    moved = FrameContext.fit(X, ids, frames, gmr + 0.01)
    context._MEMO.clear()
    ref = FrameContext.fit(X, ids, frames, gmr)
    assert again is not None and moved is not None and ref is not None
    for f in ("phase", "anchor_mean", "gains", "explained", "offset"):
        assert np.array_equal(getattr(again, f), getattr(ref, f)), f
    assert np.abs(ref.gains).max() > 0.1  # the edit did not reach the remembered gains
    assert np.array_equal(moved.gains, ref.gains)
    assert np.abs(moved.offset[..., 0, :] - ref.offset[..., 0, :] + 0.01).max() < 1e-9
    other = FrameContext.fit(X[:, ids < 4], ids[ids < 4], frames[:4], gmr)  # 4 of 5: new
    assert other is not None and not np.array_equal(other.gains, ref.gains)
    assert len(context._MEMO) == 2
    monkeypatch.setattr(context, "INTERCEPT_REG", 1e12)  # no intercept: another estimate
    flat = FrameContext.fit(X, ids, frames, gmr)
    assert flat is not None and len(context._MEMO) == 3
    assert not np.array_equal(flat.offset, ref.offset)


@pytest.fixture(scope="module")
def reach(tmp_path_factory: pytest.TempPathFactory) -> tuple[TaskFamily, DemoSet, TaskModel]:
    fam = TaskFamily("reach")
    folder = tmp_path_factory.mktemp("reach_ctx")
    fam.write_demos(folder, 5, np.random.default_rng(11))
    demos = DemoSet.from_folder(folder)
    return fam, demos, TaskModel.fit(demos, components=8)


def test_model_reports_which_frames_follow_which(reach) -> None:
    _, _, model = reach
    rep = model.report["context_explained"]
    assert set(rep) == {"A", "B"} and model.report["context"] is True
    # frame A's view of the end (fixed to B) is explained by B; B's view of the start by A
    assert rep["A"]["max_explained"] > 0.9 and rep["A"]["to_phase"] == 1.0
    assert rep["B"]["max_explained"] > 0.9 and rep["B"]["from_phase"] == 0.0


def test_save_and_load_keep_the_context(reach, tmp_path: Path) -> None:
    fam, _, model = reach
    path = model.save(tmp_path / "model.npz")
    back = TaskModel.load(path)
    assert back.context is not None
    frames = fam.context(np.random.default_rng(3))
    a, b = model.reproduce(frames, samples=50), back.reproduce(frames, samples=50)
    assert np.array_equal(a.position, b.position) and np.array_equal(a.covariance, b.covariance)
    plain = TaskModel.load(dataclasses.replace(model, context=None).save(tmp_path / "p.npz"))
    assert plain.context is None
    assert np.abs(plain.reproduce(frames, samples=50).position - a.position).max() > 1e-3


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda z: z.pop("context_gains"), "lacks \\['context_gains'\\]; a context needs all five"),
        (lambda z: z.update(context_phase=np.array([0.0, 0.5, 0.4])), "at least 2 increasing"),
        (lambda z: z.update(context_anchor_mean=np.zeros((2, 3, 3))), "has 3 anchors; 2 frames"),
        (lambda z: z.update(context_offset=np.zeros((2, 5, 4, 3))), "context_offset"),
        (lambda z: z.update(context_gains=np.full((2, 101, 4, 4), np.nan)), "context_gains"),
    ],
)
def test_bad_context_arrays_are_refused(reach, tmp_path: Path, change, message: str) -> None:
    _, _, model = reach
    path = model.save(tmp_path / "model.npz")
    with np.load(path) as f:
        z = {k: f[k] for k in f.files}
    change(z)
    np.savez(tmp_path / "bad.npz", **z)
    with pytest.raises(PbdError, match=message):
        TaskModel.load(tmp_path / "bad.npz")
