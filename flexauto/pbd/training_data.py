"""The demonstrations as the task model's training data.

Every demonstration seen from every task frame (``[s, x, y, z, qw, qx, qy, qz, extras...]``,
``p_local = R_fᵀ (p - b_f)``, ``q_local = q_f* ⊗ q``, quaternions sign-aligned per frame), the
demonstration each training point came from, the digest of a fit's inputs by which
:meth:`flexauto.pbd.model.TaskModel.validate` reuses the held-out selection's fits, and the
demonstrated frame poses the model's report lists.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np

from flexauto.demos.demoset import DemoSet
from flexauto.demos.preprocess import sign_continuous
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.frames import TaskFrame
from flexauto.pbd.manifold import Manifold

__all__ = ["canonical_sign", "demo_frames", "demo_ids", "fold_key", "project_demos"]


def canonical_sign(q: np.ndarray) -> np.ndarray:
    """A sign-continuous sequence ``(N, 4)`` whose first element's first nonzero entry is > 0."""
    q = sign_continuous(q)
    first = q[0][np.flatnonzero(q[0])[0]]
    return -q if first < 0 else q


def demo_ids(demos: DemoSet) -> np.ndarray:
    """Demonstration index of every training point, in :func:`project_demos` order.  # (N,)"""
    return np.concatenate([np.full(d.s.size, i) for i, d in enumerate(demos.demos)])


def project_demos(demos: DemoSet, manifold: Manifold) -> np.ndarray:
    """Training data seen from every frame, quaternions sign-aligned per frame.  # (P, N, A)"""
    out = []
    for name in demos.frame_names:
        seqs = []
        for d in demos.demos:
            ext = [d.extras[n][:, None] for n in demos.extra_names]
            X = np.hstack([d.s[:, None], d.position, d.quaternion, *ext])
            seqs.append(TaskFrame.from_se3(d.frames[name]).to_local(manifold, X))
        ref = canonical_sign(seqs[0][:, 4:8])
        for X in seqs:
            q = sign_continuous(X[:, 4:8])
            X[:, 4:8] = -q if np.sum(q * ref) < 0 else q
        out.append(np.concatenate(seqs))
    return np.stack(out)


def fold_key(demos: DemoSet, k: int, reg: float, est: CovarianceEstimator, context: bool) -> str:
    """Digest of everything :meth:`TaskModel._fit_k` fits on: the settings and every array,
    name and frame pose of the demonstrations."""
    h = hashlib.sha256(repr((k, reg, dataclasses.asdict(est), context, demos.frame_names,
                             demos.extra_names)).encode())  # fmt: skip
    for d in demos.demos:
        h.update(repr((d.name, d.bounds, sorted(d.extras), sorted(d.frames))).encode())
        for a in (d.s, d.position, d.quaternion, *(d.extras[n] for n in sorted(d.extras))):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        for n in sorted(d.frames):
            h.update(np.ascontiguousarray(d.frames[n].as_matrix(), dtype=float).tobytes())
    return h.hexdigest()


def demo_frames(demos: DemoSet) -> dict[str, dict[str, list[float]]]:
    """Each demonstration's task frame poses: name -> frame -> [x, y, z, qw, qx, qy, qz]."""
    return {
        d.name: {
            n: [*map(float, f.translation), *map(float, f.quaternion)] for n, f in d.frames.items()
        }
        for d in demos.demos
    }
