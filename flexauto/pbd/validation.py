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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from flexauto.demos.demoset import Demonstration, DemoSet
from flexauto.pbd.selection import path_rms
from flexauto.pbd.trajectory import TaskTrajectory

__all__ = [
    "CALIBRATION_LEVEL",
    "CENTRAL_QUANTILE",
    "TUBE_QUANTILE",
    "FrameCoverage",
    "HeldOut",
    "frame_coverage",
    "held_out",
    "leave_one_out",
    "thin",
    "tube_distances",
    "tube_fraction",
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
CALIBRATION_LEVEL = 0.8  # share of held-out points the tube scale is fitted to (model.validate)
CENTRAL_QUANTILE = _chi2_3dof_quantile(CALIBRATION_LEVEL)  # ... its 3-D Mahalanobis² quantile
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
