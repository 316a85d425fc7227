"""How well a task model generalizes, measured on the demonstrations themselves.

Leave-one-demonstration-out: fit on all demonstrations but one, reproduce the task for the
left-out demonstration's frames, compare with what the person did there. Per demonstration:
start and end error (position [mm], orientation [deg]), the path error (symmetric RMS distance
between the two paths [mm], free of timing differences), and the fraction of its points inside
the reproduced 2σ tube (position Mahalanobis distance below the 3-D quantile that holds as much
probability as ±2σ in one dimension, 95.45 %, minimised over the time steps: the tube is a
region in space). A calibrated tube holds about 95 % of held-out points; ``scale`` is the
factor on the covariance that would make it hold 95.45 % of that demonstration.

:func:`frame_coverage` says, per pair of frames, in how many of the 6 pose directions one frame
moved relative to the other across the demonstrations: a direction nobody varied cannot tell
which frame the motion follows, and a new situation that varies it is extrapolation.

Tube calibration (:meth:`flexauto.pbd.model.TaskModel.validate`, :func:`tube_scale`): the tube's
covariance factor puts :data:`CALIBRATION_LEVEL` of the held-out points inside the tube's
quantile of that level.
The level is chosen by measurement on the generated family: per task (shape x seed) the share of
the points of 48 new demonstrations (every second point), in new situations, inside the
calibrated tube of the model fitted on the task's demonstrations, and how many tasks fall within
90-99 % (range over the tasks in brackets; ``python tools/measure_family.py --tube --fresh 48``
measures the same on every point, 32 new demonstrations by default). Chosen on seeds 0-2 with 6
demonstrations: 82.5 % and 85 % both put all 12 inside, 82.5 % nearer 95 % on average; confirmed
on seeds 3-8, on 9 demonstrations and on the shipped scenes (``python
tools/measure_scene_tube.py``, 32 new demonstrations from the scenes' generator: door, 3
demonstrations, 90.8 %; pick and place, 9, 97.5 %):

======  =====================  =====================  =====================
level   6 demos, seeds 0-2     6 demos, seeds 3-8     9 demos, seeds 0-5
======  =====================  =====================  =====================
75 %    10 of 12 (89.1-98.0)   20 of 24 (88.1-99.1)   21 of 24 (88.1-97.5)
80 %    11 of 12 (89.9-98.6)   22 of 24 (89.6-99.3)   24 of 24 (90.0-98.3)
82.5 %  12 of 12 (90.8-98.8)   23 of 24 (90.6-99.5)   24 of 24 (90.1-98.4)
85 %    12 of 12 (91.2-98.9)   22 of 24 (91.4-99.7)   24 of 24 (91.8-98.8)
90 %    9 of 12 (92.2-99.3)    19 of 24 (93.8-99.8)   21 of 24 (92.6-99.4)
95.45 % 6 of 12 (94.6-99.9)    16 of 24 (94.3-100)    21 of 24 (93.9-99.8)
======  =====================  =====================  =====================

Measured with 48 new demonstrations because fewer measure the tube less precisely than the band
is wide: a task's share over 8 new demonstrations scatters by about +-3 % (the task that read
85.9 % with 8, at the 80 % level, holds 89.9 % of 48; random sets of 8 of those 48 read 86-93 %
as their 5-95 % range). Measured with 8 (``--fresh 8``, seeds 0-2) the 82.5 % level reads 9 of
12 (86.7-99.4 %: place seed 1 99.1 %, place seed 2 86.7 %, press seed 0 99.4 %), the 80 % level
11 of 12: with 8 new demonstrations a task near either edge of the band lands on one side or the
other by chance. With 4 demonstrations no level works (8-11 of 24 tasks, most tubes too wide):
folds of 3 demonstrations miss far more than the model of 4 does, by a factor that varies from
task to task (its logarithm's standard deviation 1.7, against 0.3 with 6 and 0.2 with 9
demonstrations); the model says so (:data:`FEW_FOR_TUBE`). No level puts all 36
six-demonstration tasks inside (35 at best; place seed 5 reads 99.5 %): the fold models are
fitted on one demonstration fewer, and how much worse that makes them differs between tasks.
Tried and rejected: adding the conditioned mean's estimation variance (ridge covariance times
the new situation's anchors) to each frame's covariance; per-phase scales (5-20 bins); a
covariance floor (the scale and a floor fitted to the folds' 50 % and 90 % quantiles; 8 new
demonstrations: 19 of 24 and 10 of 12 tasks against 21 and 11 at the 80 % level); the median or
mean over folds of each fold's own scale (31-34 of 36 with 6 demonstrations, no better than the
pooled quantile).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from flexauto.demos.demoset import Demonstration, DemoSet
from flexauto.pbd.selection import path_rms
from flexauto.pbd.trajectory import TaskTrajectory

__all__ = [
    "CALIBRATION_LEVEL",
    "CENTRAL_QUANTILE",
    "FEW_FOR_TUBE",
    "TUBE_QUANTILE",
    "FrameCoverage",
    "HeldOut",
    "cross_fitted_share",
    "frame_coverage",
    "held_out",
    "leave_one_out",
    "thin",
    "tube_distances",
    "tube_fraction",
    "tube_scale",
]


def _chi2_3dof_quantile(p: float) -> float:
    """Quantile of the chi-square distribution with 3 degrees of freedom (bisection on its
    closed-form CDF ``erf(sqrt(x/2)) - sqrt(2x/pi) exp(-x/2)``; no scipy at import time)."""
    lo, hi = 0.0, 100.0
    for _ in range(200):
        x = 0.5 * (lo + hi)
        cdf = math.erf(math.sqrt(x / 2)) - math.sqrt(2 * x / math.pi) * math.exp(-x / 2)
        lo, hi = (x, hi) if cdf < p else (lo, x)
    return 0.5 * (lo + hi)


TUBE_QUANTILE = _chi2_3dof_quantile(0.9545)  # 3-D Mahalanobis² of the "2σ" tube
CALIBRATION_LEVEL = 0.825  # share of held-out points the tube scale is fitted to (model.validate)
CENTRAL_QUANTILE = _chi2_3dof_quantile(CALIBRATION_LEVEL)  # ... its 3-D Mahalanobis² quantile
FEW_FOR_TUBE = 5  # fewer demonstrations: the folds cannot calibrate the tube (model.validate)
MOVE_MIN = 0.01  # a frame "moved" along a direction with at least this std [m]
TURN_MIN = float(np.deg2rad(3.0))  # ... "turned" about an axis with at least this std [rad]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(2.0 * np.arccos(np.clip(abs(float(np.dot(a, b))), 0.0, 1.0))))


def thin(demos: DemoSet, every: int) -> DemoSet:
    """Every ``every``-th sample of each demonstration (end points kept).

    Samples of one demonstration are strongly correlated, so fitting held-out folds on a
    thinned set changes the model little and costs ``every`` times less.
    """
    if every <= 1:
        return demos

    def one(d: Demonstration) -> Demonstration:
        idx = np.unique(np.r_[np.arange(0, d.s.size, every), d.s.size - 1])
        return replace(
            d, s=d.s[idx], position=d.position[idx], quaternion=d.quaternion[idx],
            extras={k: v[idx] for k, v in d.extras.items()},
        )  # fmt: skip

    return replace(demos, demos=tuple(one(d) for d in demos.demos))


def tube_distances(traj: TaskTrajectory, points: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance of ``points (N, 3)`` [m] to the tube (closest step).  # (N,)"""
    cov = traj.covariance[:, :3, :3]  # (T, 3, 3)
    prec = np.linalg.inv(cov + 1e-12 * np.eye(3))
    diff = points[:, None, :] - traj.position[None, :, :]  # (N, T, 3)
    return np.einsum("nti,tij,ntj->nt", diff, prec, diff).min(axis=1)


def tube_fraction(traj: TaskTrajectory, points: np.ndarray) -> float:
    """Fraction of ``points (N, 3)`` [m] inside the trajectory's 2σ position tube."""
    return float(np.mean(tube_distances(traj, points) <= TUBE_QUANTILE))


@dataclass(frozen=True)
class HeldOut:
    """Errors of the reproduction for one left-out demonstration.

    Attributes:
        name: The demonstration.
        start_mm: Start position error [mm].
        start_deg: Start orientation error [deg].
        end_mm: End position error [mm].
        end_deg: End orientation error [deg].
        path_mm: Symmetric RMS distance between the paths [mm].
        tube: Fraction of its points inside the 2σ tube.
        scale: The factor on the tube's covariance that would hold 95.45 % of its points.
        distances: Squared Mahalanobis distance of each of its points to the tube (not saved).
    """

    name: str
    start_mm: float
    start_deg: float
    end_mm: float
    end_deg: float
    path_mm: float
    tube: float
    scale: float = 1.0
    distances: tuple[float, ...] = field(default=(), repr=False)

    def as_dict(self) -> dict[str, float | str]:
        return {
            k: (v if isinstance(v, str) else round(v, 4))
            for k, v in vars(self).items()
            if k != "distances"
        }


def held_out(traj: TaskTrajectory, demo: Demonstration) -> HeldOut:
    """Compare a reproduction with the demonstration made in the same frames."""
    p, q = traj.position, traj.quaternion
    m2 = tube_distances(traj, demo.position)
    return HeldOut(
        name=demo.name,
        start_mm=1e3 * float(np.linalg.norm(p[0] - demo.position[0])),
        start_deg=_angle_deg(q[0], demo.quaternion[0]),
        end_mm=1e3 * float(np.linalg.norm(p[-1] - demo.position[-1])),
        end_deg=_angle_deg(q[-1], demo.quaternion[-1]),
        path_mm=1e3 * path_rms(p, demo.position),
        tube=float(np.mean(m2 <= TUBE_QUANTILE)),
        scale=float(np.quantile(m2, 0.9545) / TUBE_QUANTILE),
        distances=tuple(float(v) for v in m2),
    )


def leave_one_out(
    demos: DemoSet,
    fit: Callable[[DemoSet], object],
    which: list[int] | None = None,
    fit_on: DemoSet | None = None,
) -> list[HeldOut]:
    """Fit without each demonstration in turn and compare with it.

    Args:
        demos: The demonstrations (at least 2).
        fit: Makes a model (anything with ``reproduce(frames, samples=...)``) from a set.
        which: Indices of the demonstrations to leave out (default all).
        fit_on: The same demonstrations to fit on, e.g. thinned (default ``demos``).
    """
    out = []
    src = demos if fit_on is None else fit_on
    for i in range(len(demos)) if which is None else which:
        rest = replace(src, demos=tuple(d for j, d in enumerate(src.demos) if j != i))
        model = fit(rest)
        d = demos.demos[i]
        traj = model.reproduce(d.frames, samples=d.s.size)  # type: ignore[attr-defined]
        out.append(held_out(traj, d))
    return out


@dataclass(frozen=True)
class FrameCoverage:
    """How one frame moved relative to another across the demonstrations.

    Attributes:
        frame: The frame that moved.
        reference: The frame it moved relative to.
        moved: Position directions (of 3) with a spread of at least 1 cm.
        turned: Rotation axes (of 3) with a spread of at least 3 deg.
        weakest_move: The least varied direction, in the reference frame's axes.  # (3,)
        weakest_turn: The least varied rotation axis, in the reference frame's axes.  # (3,)
        n_demos: Demonstrations compared.
    """

    frame: str
    reference: str
    moved: int
    turned: int
    weakest_move: np.ndarray
    weakest_turn: np.ndarray
    n_demos: int

    @property
    def directions(self) -> int:
        """Explored pose directions of 6."""
        return self.moved + self.turned

    def advice(self) -> str:
        """An engineer's sentence, empty when all 6 directions were explored."""
        if self.directions == 6:
            return ""

        def axis(v: np.ndarray) -> str:
            v = v * np.sign(v[np.argmax(np.abs(v))])
            return "[" + ", ".join(f"{c:.2f}" for c in v) + f"] of {self.reference}"

        todo = []
        if self.moved < 3:
            todo.append(f"{self.frame} shifted along {axis(self.weakest_move)}")
        if self.turned < 3:
            todo.append(f"{self.frame} turned about {axis(self.weakest_turn)}")
        return (
            f"frame {self.frame} moved relative to frame {self.reference} in only "
            f"{self.directions} of 6 directions ({self.moved} of 3 shifts, {self.turned} of 3 "
            f"turns) across the {self.n_demos} demonstrations; the model cannot tell there "
            f"whether the motion follows {self.frame} or {self.reference}: show the task again "
            f"with {' and '.join(todo)}"
        )


def frame_coverage(demos: DemoSet) -> list[FrameCoverage]:
    """Relative motion of every pair of frames (later frame relative to earlier)."""
    from scipy.spatial.transform import Rotation  # here: `flexauto --help` loads no scipy

    out = []
    names = demos.frame_names
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            rel = [d.frames[names[a]].inverse() @ d.frames[names[b]] for d in demos.demos]
            pos = np.array([r.translation for r in rel])  # (D, 3)
            rots = Rotation.from_matrix(np.array([r.rotation for r in rel]))
            mean = rots.mean()
            rv = (mean.inv() * rots).as_rotvec()  # (D, 3) about the mean relative rotation
            rv = rv @ mean.as_matrix().T  # in the reference frame's axes
            moved, wm = _spread(pos, MOVE_MIN)
            turned, wt = _spread(rv, TURN_MIN)
            out.append(FrameCoverage(names[b], names[a], moved, turned, wm, wt, len(rel)))
    return out


def _spread(x: np.ndarray, threshold: float) -> tuple[int, np.ndarray]:
    """Directions with a standard deviation of at least ``threshold``, and the weakest one."""
    c = x - x.mean(axis=0)
    if len(x) < 2:
        return 0, np.array([1.0, 0.0, 0.0])
    _, sv, vt = np.linalg.svd(c, full_matrices=True)
    std = np.zeros(3)
    std[: sv.size] = sv / np.sqrt(len(x) - 1)
    return int(np.sum(std >= threshold)), vt[-1]


def tube_scale(distances: Sequence[np.ndarray]) -> float:
    """The tube's covariance factor from held-out squared Mahalanobis distances (one array per
    left-out demonstration): their pooled :data:`CALIBRATION_LEVEL` quantile over the 3-D
    chi-square's."""
    return float(np.quantile(np.concatenate(distances), CALIBRATION_LEVEL)) / CENTRAL_QUANTILE


def cross_fitted_share(distances: Sequence[np.ndarray]) -> float:
    """Share of all held-out points inside the 2σ tube when each demonstration's points are
    judged by the scale :func:`tube_scale` calibrates on the other demonstrations."""
    inside = [
        d <= TUBE_QUANTILE * tube_scale([e for j, e in enumerate(distances) if j != i])
        for i, d in enumerate(distances)
    ]
    return float(np.mean(np.concatenate(inside)))
