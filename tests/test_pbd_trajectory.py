"""TaskTrajectory: the traj.npz contract of DESIGN.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from flexauto.errors import PbdError
from flexauto.geometry import SE3
from flexauto.pbd.trajectory import TaskTrajectory


def _traj(T: int = 10) -> TaskTrajectory:
    q = np.tile([1.0, 0, 0, 0], (T, 1))
    frames = json.dumps(
        {"frames": {"door": {"position": [0.5, 0, 0.3], "quaternion": [1, 0, 0, 0]}}}
    )
    return TaskTrajectory(
        t=np.linspace(0, 2, T), position=np.zeros((T, 3)), quaternion=q,
        covariance=np.tile(np.eye(6), (T, 1, 1)), extras={"grip": np.ones(T)},
        extras_variance={"grip": np.full(T, 0.1)}, frames_json=frames,
    )  # fmt: skip


def test_save_load_roundtrip(tmp_path: Path) -> None:
    tr = _traj()
    path = tr.save(tmp_path / "sub" / "traj.npz")
    with np.load(path) as z:
        assert {"t", "position", "quaternion", "covariance", "grip", "frames_json"} <= set(z.files)
        assert z["covariance"].shape == (10, 6, 6) and z["grip"].shape == (10,)
    back = TaskTrajectory.load(path)
    assert np.array_equal(back.position, tr.position) and back.extras.keys() == {"grip"}
    assert back.frames()["door"].is_close(SE3.from_translation([0.5, 0, 0.3]))
    assert back.pose(3).is_close(SE3.identity()) and len(back) == 10 and back.duration == 2.0
    assert (
        repr(back) == "TaskTrajectory(steps=10, duration=2.000 s, extras=['grip'], frames=['door'])"
    )
    assert not list(path.parent.glob("*.tmp"))  # atomic write leaves no temp file


def test_errors(tmp_path: Path) -> None:
    bad = _traj()
    bad.extras["t"] = bad.t
    with pytest.raises(PbdError, match=r"extra dimension name\(s\) \['t'\] clash"):
        bad.save(tmp_path / "x.npz")
    np.savez(tmp_path / "y.npz", t=np.zeros(3))
    with pytest.raises(PbdError, match=r"y\.npz: missing array\(s\) \['position'"):
        TaskTrajectory.load(tmp_path / "y.npz")
    with pytest.raises(PbdError, match=r"z\.npz: no such file"):
        TaskTrajectory.load(tmp_path / "z.npz")
