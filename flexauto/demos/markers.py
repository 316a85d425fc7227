"""Marker trajectories into rigid-body poses: a recording's markers, occlusions up to the
layout's ``max_gap`` interpolated, least-squares rigid fits of a body's markers, and the repair
of two swapped labels where exchanging them brings the fit under ``max_residual``."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from flexauto.demos.layout import Layout
from flexauto.errors import DemoError
from flexauto.geometry import SE3

__all__ = ["UNITS", "Recording", "fill_gaps", "fit_rigid", "track_body"]

UNITS = {"mm": 1e-3, "cm": 1e-2, "m": 1.0, "millimeters": 1e-3, "centimeters": 1e-2,
          "meters": 1.0}  # fmt: skip


@dataclass(frozen=True, eq=False)
class Recording:
    """Marker trajectories of one capture, in metres, NaN where occluded.

    Attributes:
        path: The file.
        t: Sample times [s].  # (T,)
        markers: Positions by label [m].  # each (T, 3)
    """

    path: Path
    t: np.ndarray
    markers: dict[str, np.ndarray]


def fit_rigid(model: np.ndarray, observed: np.ndarray) -> tuple[SE3, float]:
    """Least-squares rigid transform with ``observed ≈ R @ model + t``, and the RMS residual [m].

    Args:
        model: Marker positions in the body frame.  # (M, 3)
        observed: The same markers in the world.  # (M, 3)
    """
    mc, oc = model.mean(axis=0), observed.mean(axis=0)
    with warnings.catch_warnings():  # a degenerate fit ("not uniquely defined") shows in the
        warnings.simplefilter("ignore", UserWarning)  # residual, which the caller checks
        rot, _ = Rotation.align_vectors(observed - oc, model - mc)
    R = rot.as_matrix()
    t = oc - R @ mc
    res = observed - (model @ R.T + t)
    return SE3(R, t), float(np.sqrt(np.mean(np.sum(res**2, axis=1))))


def fill_gaps(rec: Recording, labels: list[str], max_gap: float) -> dict[str, np.ndarray]:
    out = {}
    for lab in labels:
        if lab not in rec.markers:
            known = sorted(rec.markers)
            raise DemoError(f"{rec.path}: marker {lab!r} of the layout is not in the file "
                            f"(markers: {known})")  # fmt: skip
        x = np.array(rec.markers[lab])
        bad = np.isnan(x).any(axis=1)
        if bad.all():
            raise DemoError(f"{rec.path}: marker {lab!r} is never visible")
        edges = np.flatnonzero(np.diff(np.r_[0, bad.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):  # occluded samples a..b-1
            inner = a > 0 and b < len(x)
            span = float(rec.t[b] - rec.t[a - 1]) if inner else np.inf
            if span > max_gap:
                how = (
                    f"a {span:.3f} s gap"
                    if inner
                    else "at the start of the recording"
                    if a == 0
                    else "at the end of the recording"
                )
                raise DemoError(
                    f"{rec.path}: marker {lab!r} occluded t = {rec.t[a]:.3f}..{rec.t[b - 1]:.3f} "
                    f"s ({how}); gaps up to max_gap = {max_gap} s between visible samples are "
                    "interpolated"
                )
            w = (rec.t[a:b] - rec.t[a - 1]) / (rec.t[b] - rec.t[a - 1])
            x[a:b] = x[a - 1] + w[:, None] * (x[b] - x[a - 1])
        out[lab] = x
    return out


def track_body(
    rec: Recording, body: str, model: dict[str, np.ndarray], layout: Layout, repairs: list[str]
) -> list[SE3]:
    labels = list(model)
    obs = np.stack([fill_gaps(rec, labels, layout.max_gap)[lab] for lab in labels], axis=1)
    M = np.stack([model[lab] for lab in labels])
    poses = []
    swapped: dict[tuple[str, str], list[float]] = {}
    for k in range(len(rec.t)):
        pose, r = fit_rigid(M, obs[k])
        if r > layout.max_residual:
            best = None
            for i in range(len(labels)):
                for j in range(i + 1, len(labels)):
                    o = obs[k].copy()
                    o[[i, j]] = o[[j, i]]
                    p2, r2 = fit_rigid(M, o)
                    if r2 <= layout.max_residual and (best is None or r2 < best[1]):
                        best = (p2, r2, labels[i], labels[j])
            if best is None:
                worst = labels[int(np.argmax(np.linalg.norm(obs[k] - (M @ pose.rotation.T
                                                                       + pose.translation),
                                                            axis=1)))]  # fmt: skip
                raise DemoError(
                    f"{rec.path}: {body} fit residual {1e3 * r:.1f} mm at t = {rec.t[k]:.3f} s "
                    f"(limit {1e3 * layout.max_residual:.1f} mm), worst marker {worst!r}; no "
                    "exchange of two labels repairs it"
                )
            pose = best[0]
            swapped.setdefault((best[2], best[3]), []).append(float(rec.t[k]))
        poses.append(pose)
    for (a, b), ts in swapped.items():
        repairs.append(
            f"{rec.path.name}: markers {a!r} and {b!r} of {body} were swapped in {len(ts)} "
            f"sample(s), t = {min(ts):.3f}..{max(ts):.3f} s; exchanged back"
        )
    return poses
