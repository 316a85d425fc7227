"""Task frames: pose and general affine frames, projection to local and back."""

from __future__ import annotations

import numpy as np
import pytest

from flexauto.errors import PbdError
from flexauto.geometry import SE3, rot_x, rot_z
from flexauto.pbd.frames import TaskFrame, frames_from_poses
from flexauto.pbd.manifold import Manifold


def test_pose_frame_roundtrip() -> None:
    M = Manifold.pose(n_extra=1)
    pose = SE3(rot_z(0.7) @ rot_x(0.3), [0.4, -0.2, 0.3])
    f = TaskFrame.from_se3(pose)
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    X = np.column_stack([np.linspace(0, 1, 5), rng.normal(size=(5, 3)), q, np.ones(5)])
    L = f.to_local(M, X)
    assert np.allclose(L[:, 1:4], pose.inverse().apply(X[:, 1:4]))
    assert np.array_equal(L[:, [0, 8]], X[:, [0, 8]])  # time and extras untouched
    out = M.split(1)[1]
    W, C = f.to_world(out, L[:, 1:], np.tile(np.eye(7), (5, 1, 1)))
    assert np.allclose(W, X[:, 1:], atol=1e-12)
    R = pose.rotation
    assert np.allclose(C[0, :3, :3], R @ R.T) and np.allclose(C[0, 3:6, 3:6], np.eye(3))
    assert "TaskFrame(b=" in repr(f)


def test_affine_frame_with_reflection() -> None:
    M = Manifold.euclidean(1, 2)
    A = np.array([[0.0, -0.3], [-0.3, 0.0]])  # a scaled reflection, det < 0
    f = TaskFrame.from_affine(A, [0.1, 0.2])
    X = np.array([[0.5, 1.0, 2.0]])
    L = f.to_local(M, X)
    assert np.allclose(A @ L[0, 1:] + [0.1, 0.2], X[0, 1:])
    W, C = f.to_world(M.split(1)[1], L[:, 1:], np.eye(2)[None])
    assert np.allclose(W, X[:, 1:]) and np.allclose(C[0], A @ A.T)


def test_frame_errors() -> None:
    with pytest.raises(PbdError, match="invertible 2x2 A"):
        TaskFrame.from_affine(np.zeros((2, 2)), [0, 0])
    with pytest.raises(PbdError, match=r"missing \['place'\], unknown \['plaice'\]"):
        frames_from_poses({"pick": SE3.identity(), "plaice": SE3.identity()}, ("pick", "place"))
    with pytest.raises(PbdError, match="does not fit block 1"):
        TaskFrame.from_affine(np.eye(2), [0, 0]).to_local(Manifold.pose(), np.zeros((1, 8)))
