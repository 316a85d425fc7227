"""Rerun recordings (``.rrd``) of the task model and its reproduction (rerun-sdk 0.41).

Entities: ``demos/<frame>/<demo>`` (line strips in frame coordinates), ``gmm/<frame>``
(2σ ellipsoids of the position block), ``world/reproduction`` and ``world/tube``, and time
series ``series/position/{x,y,z}`` and ``series/<extra>`` on the ``step`` timeline.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import rerun as rr

from flexauto.pbd.model import TaskModel
from flexauto.pbd.trajectory import TaskTrajectory

__all__ = ["record"]


def _ellipsoids(mu: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres ``(K, 3)``, 2σ half sizes ``(K, 3)`` and xyzw quaternions ``(K, 4)``."""
    from scipy.spatial.transform import Rotation

    w, v = np.linalg.eigh(cov)
    v = v * np.where(np.linalg.det(v) < 0, -1.0, 1.0)[:, None, None]
    return mu, 2.0 * np.sqrt(np.maximum(w, 0.0)), Rotation.from_matrix(v).as_quat()


def record(path: str | Path, model: TaskModel, traj: TaskTrajectory | None = None) -> Path:
    """Write a recording of ``model`` (and of ``traj`` if given) atomically; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    rec = rr.RecordingStream("flexauto_pbd")
    try:
        rec.save(tmp)
        n_demo = len(model.demo_names)
        for j, name in enumerate(model.frame_names):
            X = model.data[j]
            for d, idx in zip(
                model.demo_names, np.array_split(np.arange(X.shape[0]), n_demo), strict=True
            ):
                rec.log(f"demos/{name}/{d}", rr.LineStrips3D([X[idx, 1:4]], radii=0.001))
            c, h, q = _ellipsoids(model.gmm.means[j, :, 1:4], model.gmm.covariances[j, :, 1:4, 1:4])
            rec.log(f"gmm/{name}", rr.Ellipsoids3D(centers=c, half_sizes=h, quaternions=q))
        if traj is not None:
            rec.log("world/reproduction", rr.LineStrips3D([traj.position], radii=0.002))
            sel = slice(None, None, max(1, len(traj) // 50))
            c, h, q = _ellipsoids(traj.position[sel], traj.covariance[sel, :3, :3])
            rec.log("world/tube", rr.Ellipsoids3D(centers=c, half_sizes=h, quaternions=q))
            for k in range(len(traj)):
                rec.set_time("step", sequence=k)
                rec.set_time("time", duration=float(traj.t[k]))
                for c_i, axis in enumerate("xyz"):
                    rec.log(f"series/position/{axis}", rr.Scalars(float(traj.position[k, c_i])))
                for n, v in traj.extras.items():
                    rec.log(f"series/{n}", rr.Scalars(float(v[k])))
        rec.flush()
        rec.disconnect()
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
