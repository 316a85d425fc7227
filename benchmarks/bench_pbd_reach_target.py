"""pbdlib-python's ``reach_target`` demonstrations, each left out in turn (issue 10).

The must-hold of issue 10: the leave-one-out RMSE on this set stays within 1.1x of the 6.51
the issue quotes (how that figure was computed is not recorded in the project: the model, K
and error definition below are this script's, so the ratio compares like with like only
approximately; the 2-D TP-GMM rows are the closest to what pbdlib fits). The data is not
shipped with this project (and CI has no network): it is
``pbdlib/data/gui/reach_target.npy`` of pbdlib-python (e.g. the GitHub copy
``itohdak/pbdlib-python``); pass its path with ``--data``. The file is a NumPy pickle of a
dict (``x``: 9 demonstrations of 2-D positions ``(T_n, 2)``, ``A``/``b``: two frames per time
step ``(T_n, 2, 2, 2)``/``(T_n, 2, 2)``, constant over time; ``dx``, ``obj_x`` unused); it is
read with an unpickler that accepts nothing but NumPy arrays and dtypes.

Per demonstration left out: fit on the other 8, reproduce at its time steps for its frames,
and take the mean squared position error over the steps; the figure is the square root of the
mean over the 9 folds, in the file's units (the GUI's, about +-50 across the set). Models:
the TP-GMM in 2-D (time, x, y) with plain EM and with the default estimator
(:class:`~flexauto.pbd.estimator.CovarianceEstimator`), and :meth:`TaskModel.fit
<flexauto.pbd.model.TaskModel.fit>`'s default (the frame-conditioned model) with the set
lifted to 3-D: positions read as millimetres in the plane z = 0, the frames turned about z,
the tool orientation fixed. Run from the repository root:
``python benchmarks/bench_pbd_reach_target.py --data PATH [--components 3 4 6]``.
"""

from __future__ import annotations

import argparse
import io
import os
import pickle
import time
from pathlib import Path

import numpy as np

from flexauto.demos.demoset import Demonstration, DemoSet
from flexauto.geometry import SE3
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.frames import TaskFrame
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.model import TaskModel
from flexauto.pbd.tpgmm import TPGMM

REFERENCE = 6.51  # the issue's leave-one-out RMSE before its changes (definition not recorded)
M2 = Manifold.euclidean(1, 2)


class _ArraysOnly(pickle.Unpickler):
    """Unpickles NumPy arrays and dtypes, refuses any other class."""

    def find_class(self, module: str, name: str):
        allowed = {
            ("numpy", "ndarray"): np.ndarray,
            ("numpy", "dtype"): np.dtype,
            ("numpy.core.multiarray", "_reconstruct"): np.ndarray.__reduce__(np.zeros(1))[0],
            ("numpy._core.multiarray", "_reconstruct"): np.ndarray.__reduce__(np.zeros(1))[0],
        }
        if (module, name) not in allowed:
            raise pickle.UnpicklingError(f"{module}.{name}: only NumPy arrays are read")
        return allowed[module, name]


def load(path: Path) -> dict:
    """The demonstrations dict of a pbdlib GUI ``.npy`` file."""
    raw = path.read_bytes()
    if raw[:6] != b"\x93NUMPY":
        raise SystemExit(f"{path}: not a .npy file")
    width = 2 if raw[6] == 1 else 4  # header length field of format 1.0, else 2.0 / 3.0
    start = 8 + width + int.from_bytes(raw[8 : 8 + width], "little")
    obj = _ArraysOnly(io.BytesIO(raw[start:]), encoding="latin1").load()
    return obj[()] if isinstance(obj, np.ndarray) else obj


def tpgmm_loo(d: dict, K: int, estimator: CovarianceEstimator | None) -> float:
    """Leave-one-out RMSE of the 2-D TP-GMM."""
    n = len(d["x"])
    demos, frames, local = [], [], []
    for i in range(n):
        x = np.asarray(d["x"][i], dtype=float)
        D = np.column_stack([np.linspace(0.0, 1.0, len(x)), x])  # (T, 3): t, x, y
        fr = [TaskFrame.from_affine(d["A"][i][0, j], d["b"][i][0, j]) for j in range(2)]
        demos.append(D)
        frames.append(fr)
        local.append(np.stack([f.to_local(M2, D) for f in fr]))
    errs = []
    for i in range(n):
        keep = [j for j in range(n) if j != i]
        data = np.concatenate([local[j] for j in keep], axis=1)
        ids = np.concatenate([np.full(local[j].shape[1], k) for k, j in enumerate(keep)])
        model = TPGMM.fit(data, M2, K, estimator=estimator, demo_ids=ids)
        mu = model.reproduce(frames[i], demos[i][:, 0])[0]
        errs.append(np.mean(np.sum((mu - demos[i][:, 1:]) ** 2, axis=1)))
    return float(np.sqrt(np.mean(errs)))


def _lifted(d: dict, samples: int = 200) -> tuple[DemoSet, list[np.ndarray]]:
    """The set as 3-D pose demonstrations (mm read as m / 1000, plane z = 0), resampled to
    ``samples`` steps as ``DemoSet.from_folder`` does, and the original positions [m]."""
    out, orig = [], []
    for i, x in enumerate(d["x"]):
        x0 = np.asarray(x, dtype=float)
        u = np.linspace(0.0, 1.0, len(x0))
        s = np.linspace(0.0, 1.0, samples)
        x = np.column_stack([np.interp(s, u, x0[:, c]) for c in range(2)])
        orig.append(np.column_stack([1e-3 * x0, np.zeros(len(x0))]))
        frames = {}
        for j, name in enumerate(("start", "target")):
            R = np.eye(3)
            R[:2, :2] = d["A"][i][0, j]
            b = np.r_[1e-3 * np.asarray(d["b"][i][0, j], dtype=float), 0.0]
            frames[name] = SE3(R, b)
        pos = np.column_stack([1e-3 * x, np.zeros(len(x))])
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(x), 1))
        out.append(Demonstration(f"demo_{i}", s, pos, quat, {}, frames, (0.0, 1.0)))
    return DemoSet(tuple(out), ("start", "target"), ()), orig


def taskmodel_loo(d: dict, K: int) -> float:
    """Leave-one-out RMSE of ``TaskModel.fit``'s default on the lifted set [file units]."""
    demos, orig = _lifted(d)
    errs = []
    for i, left in enumerate(demos.demos):
        rest = DemoSet(tuple(x for j, x in enumerate(demos.demos) if j != i), demos.frame_names, ())
        model = TaskModel.fit(rest, components=K)
        traj = model.reproduce(left.frames, samples=len(orig[i]))
        errs.append(np.mean(np.sum((traj.position - orig[i]) ** 2, axis=1)))
    return 1e3 * float(np.sqrt(np.mean(errs)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="reach_target.npy")
    parser.add_argument("--components", type=int, nargs="+", default=[3, 4, 6, 8])
    parser.add_argument("--no-taskmodel", action="store_true", help="only the 2-D TP-GMM")
    args = parser.parse_args()
    d = load(args.data)
    print(f"{args.data}: {len(d['x'])} demonstrations, "
          f"{sum(len(x) for x in d['x'])} points, 2 frames")  # fmt: skip
    print(f"{'model':42s} {'K':>3s} {'LOO RMSE':>9s} {'ref':>5s} {'ratio':>6s} {'s':>5s}")
    shrink = CovarianceEstimator()
    variants = [
        ("TP-GMM 2-D, plain EM", lambda K: tpgmm_loo(d, K, None)),
        ("TP-GMM 2-D, default estimator", lambda K: tpgmm_loo(d, K, shrink)),
    ]
    if not args.no_taskmodel:
        variants.append(("TaskModel.fit default (lifted to 3-D)", lambda K: taskmodel_loo(d, K)))
    for K in args.components:
        for name, fn in variants:
            t0 = time.perf_counter()
            rmse = fn(K)
            dt = time.perf_counter() - t0
            print(f"{name:42s} {K:3d} {rmse:9.3f} {REFERENCE:5.2f} {rmse / REFERENCE:6.3f} "
                  f"{dt:5.1f}")  # fmt: skip
    print(f"ratio <= 1.1 is the must-hold; load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
