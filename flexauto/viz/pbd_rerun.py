"""Rerun recordings (``.rrd``) of the task model and its reproduction (rerun-sdk 0.41).

Entities: ``demos/<frame>/<demo>`` (line strips in frame coordinates), ``gmm/<frame>``
(2σ ellipsoids of the position block), ``world/reproduction`` and ``world/tube``, and time
series ``series/position/{x,y,z}`` and ``series/<extra>`` on the ``step`` timeline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from flexauto.pbd.model import TaskModel
from flexauto.pbd.trajectory import TaskTrajectory
from flexauto.viz.rrd import ellipsoids, recording

__all__ = ["record"]


def record(path: str | Path, model: TaskModel, traj: TaskTrajectory | None = None) -> Path:
    """Write a recording of ``model`` (and of ``traj`` if given) atomically; returns the path."""
    path = Path(path)
    with recording(path, "flexauto_pbd") as rec:
        n_demo = len(model.demo_names)
        for j, name in enumerate(model.frame_names):
            X = model.data[j]
            for d, idx in zip(
                model.demo_names, np.array_split(np.arange(X.shape[0]), n_demo), strict=True
            ):
                rec.log(f"demos/{name}/{d}", rr.LineStrips3D([X[idx, 1:4]], radii=0.001))
            c, h, q = ellipsoids(model.gmm.means[j, :, 1:4], model.gmm.covariances[j, :, 1:4, 1:4])
            rec.log(f"gmm/{name}", rr.Ellipsoids3D(centers=c, half_sizes=h, quaternions=q))
        if traj is not None:
            rec.log("world/reproduction", rr.LineStrips3D([traj.position], radii=0.002))
            sel = slice(None, None, max(1, len(traj) // 50))
            c, h, q = ellipsoids(traj.position[sel], traj.covariance[sel, :3, :3])
            rec.log("world/tube", rr.Ellipsoids3D(centers=c, half_sizes=h, quaternions=q))
            for k in range(len(traj)):
                rec.set_time("step", sequence=k)
                rec.set_time("time", duration=float(traj.t[k]))
                for c_i, axis in enumerate("xyz"):
                    rec.log(f"series/position/{axis}", rr.Scalars(float(traj.position[k, c_i])))
                for n, v in traj.extras.items():
                    rec.log(f"series/{n}", rr.Scalars(float(v[k])))
    return path
