"""The task trajectory, the value passed from the trajectory generator to the later stages."""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexauto.errors import PbdError
from flexauto.geometry import SE3
from flexauto.pbd.traj_file import read_traj

__all__ = ["TaskTrajectory", "atomic_savez"]

_CORE = ("t", "position", "quaternion", "covariance", "frames_json", "extra_names")


def atomic_savez(path: str | Path, **arrays: object) -> Path:
    """``np.savez`` to a temporary file next to ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


@dataclass(frozen=True, eq=False)
class TaskTrajectory:
    """Mean pose and uncertainty tube of the task, at every time step.

    Attributes:
        t: Time [s].  # (T,)
        position: Tool (tcp) position, world [m].  # (T, 3)
        quaternion: Tool orientation ``(w, x, y, z)``, unit, sign-continuous.  # (T, 4)
        covariance: Covariance of position [m] then rotation [rad] (small rotation vector in
            world axes, ``R = exp([ω]x) R_mean``).  # (T, 6, 6)
        extras: Extra learned dimensions by name, e.g. ``grip``.  # each (T,)
        extras_variance: Their variances.  # each (T,)
        frames_json: The task frames used, in ``frames.json`` format.
    """

    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    covariance: np.ndarray
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    extras_variance: dict[str, np.ndarray] = field(default_factory=dict)
    frames_json: str = '{"frames": {}}'

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return float(self.t[-1] - self.t[0])

    def pose(self, k: int) -> SE3:
        """The pose at step ``k``."""
        return SE3.from_pos_quat(self.position[k], self.quaternion[k])

    def frames(self) -> dict[str, SE3]:
        """The task frames used for this trajectory."""
        doc = json.loads(self.frames_json)["frames"]
        return {n: SE3.from_pos_quat(f["position"], f["quaternion"]) for n, f in doc.items()}

    def save(self, path: str | Path) -> Path:
        """Write ``traj.npz`` atomically (keys of DESIGN.md, extras by name)."""
        clash = [n for n in self.extras if n in _CORE or n.endswith("_var")]
        if clash:
            raise PbdError(f"extra dimension name(s) {clash} clash with trajectory keys")
        arrays: dict[str, object] = {
            "t": self.t,
            "position": self.position,
            "quaternion": self.quaternion,
            "covariance": self.covariance,
            "frames_json": np.array(self.frames_json),
            "extra_names": np.array(json.dumps(list(self.extras))),
        }
        for n, v in self.extras.items():
            arrays[n] = v
            arrays[f"{n}_var"] = self.extras_variance.get(n, np.zeros_like(v))
        return atomic_savez(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> TaskTrajectory:
        """Read a ``traj.npz`` written by :meth:`save`.

        Raises:
            PbdError: Anything :func:`flexauto.pbd.traj_file.read_traj` refuses, or no
                ``covariance`` array.
        """
        data = read_traj(path, PbdError)
        if "covariance" not in data:
            raise PbdError(f"{path}: missing array 'covariance' (T, 6, 6); it has {sorted(data)}")
        names = json.loads(str(data.get("extra_names", "[]")))
        return cls(
            t=data["t"],
            position=data["position"],
            quaternion=data["quaternion"],
            covariance=data["covariance"],
            extras={n: data[n] for n in names},
            extras_variance={n: data[f"{n}_var"] for n in names if f"{n}_var" in data},
            frames_json=str(data.get("frames_json", '{"frames": {}}')),
        )

    def __repr__(self) -> str:
        return (
            f"TaskTrajectory(steps={len(self)}, duration={self.duration:.3f} s, "
            f"extras={list(self.extras)}, frames={list(json.loads(self.frames_json)['frames'])})"
        )
