"""Each frame's local motion conditioned on where the other task frames are.

Why: in a free move between two frames that move independently (the tool leaves a pose fixed to
frame A and heads for a pose fixed to frame B) the motion seen from A depends on where B sits
relative to A: ``x_A(s) = (1 - w) a + w (t_AB + R_AB b)``. A TP-GMM estimates each frame's local
mean by averaging over demonstrations in which the *other* frame sat elsewhere, so at a new
situation both frames' means are wrong by an amount proportional to how far the other frame moved,
and as the two errors are perfectly correlated the product of Gaussians cannot cancel them: on
the generated task family (:mod:`flexauto.demos.taskfamily`) the whole path then misses the
generating motion by 8-14 mm (median), 30 mm at worst, while the frame-fixed parts are within 2 mm.

What: a motion made of poses rigidly attached to frames, and blends between them, is *linear* in
the other frames' origins and axes seen from a frame. So each frame's local tool pose is written
as four vectors (the tool position and its three axes scaled to :data:`RADIUS`,
:mod:`flexauto.pbd.anchors`), and each vector
at phase ``s`` as the across-demonstration mean plus ``Σ_i β_i(s) (a_i - ā_i)``, where ``a_i`` are
the other frames' origins and axis tips (:func:`anchors`) seen from that frame, and ``β_i(s)``
are scalars (the same for the three coordinates: a rigid attachment). With ``m = 4`` anchors per
other frame this is ``m`` unknowns per vector and phase, from three equations per demonstration.
The gains are ridge estimates whose strength is chosen per phase by leave-one-demonstration-out
error, as is the subset of other frames a vector follows (none, no gain, is a candidate, so a
frame-fixed piece, where the other frames explain nothing, is left alone). The residuals count
only across the path (:func:`~flexauto.pbd.context_estimate.across_path`): timing
differences between demonstrations are not the situation's doing. Each fit has an intercept too
(a correction ``c0(s)`` of the demonstrations' mean, see
:func:`~flexauto.pbd.ridge_loo.ridge_fit`), because the plain mean is not the centre of a
fit that ignores the along-path part: at a phase where demonstration ``n`` is ``δ_n`` ahead in a
transit toward ``d_n``, the mean carries ``mean(δ_n d_n)``, which points across every new path
``d`` and is no gain's doing; without the intercept, leave-one-out preferred a spurious frame
that soaked it up (frame C in ``place``'s A-to-B transit: 9 mm leave-one-out error following B
only, 6 mm following B and C, and 37 mm off in a new situation with C). Along the mean motion
the intercept is held at zero (:data:`ALONG_REG`): there it would trade with the
demonstrations' average timing, which stays the nominal one. At reproduction each frame's mean
is the demonstrations' phase-aligned mean plus the intercept (``offset`` from the GMR mean)
moved by the gains times the new situation's anchors;
orientation from the moved axes by the nearest rotation (polar decomposition); the frame's
position and orientation covariances shrink to the share of the spread the other frames leave
unexplained (leave-one-out, at least :data:`KEEP`). The product and GMR are the TP-GMM's; the
tube is calibrated afterwards (:meth:`flexauto.pbd.model.TaskModel.validate`).

Measured on the family (``python tools/measure_family.py``: 4 shapes x 3 seeds, 6
demonstrations, 16 Gaussians, 8 new situations each, load 9.6): whole-path RMS distance of the
generating motion to the reproduced path [mm], median over situations and seeds (worst), and
the worst start/end:

================================  ===========  ===========  ===========  ===========  ============
model                             reach        arc          place        press        start/end
================================  ===========  ===========  ===========  ===========  ============
TP-GMM, plain EM                  19.4 (51.1)  14.4 (39.5)  23.5 (69.7)  21.5 (40.2)  144 mm, 47°
TP-GMM, shrinkage                 13.2 (32.8)   9.1 (28.9)  10.5 (25.2)  13.9 (28.0)  8.8 mm, 2.8°
conditioned, plain EM              1.6 (2.7)    1.2 (1.8)    2.0 (3.0)    1.9 (3.8)   3.0 mm, 1.5°
conditioned, shrinkage (default)   1.2 (2.3)    0.9 (1.4)    1.3 (2.5)    1.4 (2.4)   1.4 mm, 1.0°
================================  ===========  ===========  ===========  ===========  ============

The intercept, measured alone (default model, ``--per-context`` shows where each situation
misses): without it the worst situations were 8.5 mm (place) and 6.1 mm (press) on seeds 0-2,
all in the A-to-B transit (phase 0.2-0.45); with it, 2.5 mm on seeds 0-8, and on seeds 9-14,
which were not looked at while choosing, 3.1 mm worst against 5.6 mm without. The choice is
insensitive: :data:`INTERCEPT_REG` 0.001-0.1 and :data:`ALONG_REG` 10-100 give the same worst
cases within 0.1 mm; an intercept penalised only isotropically (no :data:`ALONG_REG`) is not:
11.6 mm at 0.01, 2.5 mm at 0.1, 5.4 mm at 1.

The intercept and the shipped pick-and-place placement: ``flexauto demo``'s figure (where the twin
sets the cube down, 0.26 mm in a 5.82 s ranked task today) measures neither the intercept nor the
task model's accuracy (``python tools/measure_placement.py --models``, and ``--no-intercept`` for
the twin runs). The intercept moves the reproduced tcp at the grip edges by 0.02 mm (against
``task.toml``'s event poses, with / without: grasp 1.16 / 1.14 mm, release 0.61 / 0.60 mm, path to
the generating motion 1.01 / 0.99 mm; over 24 new situations of the scene's generator the median
path is 1.06 / 1.12 mm). The placement follows the trajectory one to one (the release moved 0.5 mm
along x or y moves it 0.50 mm; the grasp moved 0.5 mm along y moves it 0.40 mm the other way: the
cube is held where it was gripped), but the cube also slides about 0.6 mm in the gripper during the
transit, by an amount that depends on the robot and its time law. (Figures of this paragraph are
from before session 6's synchronised gripper, ``control/gripper.py``: the cube no longer moves in
the grip, and the same demo places 0.61 mm, set by the trajectory at the events and the drop;
since session 7 the reproduction stands at ``task.toml``'s events while the grip changes,
:mod:`flexauto.pbd.events`, and the demo places 0.017 mm.)
On today's best robot the
trajectories with and without the intercept place 0.26 / 0.27 mm (ranked timing; 0.29 / 0.25 mm at
the trajectory's own); on the robot synthesis ranks first without the intercept (6.06 s), 0.57 /
0.63 mm (0.88 / 0.91 mm); a trajectory corrected to pass exactly through both event poses places
0.69 mm; the 0.108 mm of z in every placement is the twin's resting contact depth. So the 0.05 mm
between 0.217 mm (5.742 s) without and 0.2695 mm (5.867 s) with the intercept, measured before the
IK step change of 2cdd3d6, is within what the ranked robot and its slip change, and no estimator of
the intercept (shrunk by its standard error, or used only where the timing residual needs it) can
be chosen by that figure. Measured anyway: the intercept shrunk toward zero by positive-part
James-Stein with its jackknife variance over the left-out fits (the held-out choice of frames and
strength unchanged) zeroes 85 % of the phases' intercepts and leaves the family as it was (6
demonstrations, seeds 0-2, 16 Gaussians: every shape's median and worst path within 0.02 mm of the
full intercept's, worst start/end 1.3 mm; 5 demonstrations of ``place``, seeds 0-5: 3.66 mm worst
against 3.68), and the scene's trajectory too (grasp 1.14, release 0.59, path 1.02 mm), but the
demo then ranks the other robot first (6.06 s) and places 0.59 mm: that 0.02 mm change of the
trajectory moves today's best robot's ranked time from 5.82 to 6.15 s. The shipped figures pick a
robot, not an estimator; not adopted. Taking the intercept only where the held-out error needs it
(a candidate of :func:`~flexauto.pbd.ridge_loo.ridge_loo` beside the frames, counted as two
frames in the parsimony order) was rejected on the family: with 5 demonstrations of ``place``
(4 Gaussians, seeds 0-5, 8 new situations each) the worst path was 8.2 mm and the worst
start/end 6.3 mm, against 3.7 mm and 2.0 mm with the intercept everywhere, and the held-out
folds (fitted on 5 of 6) then misjudge the tube.

Steps of the design, each measured the same way on 2 seeds (median whole-path RMS, reach / arc /
place / press): gains fitted at equal phases, on the full residual: 3.7 / 2.6 / 8.3 / 5.2;
fitted to the deviations across the path only (demonstrations differ in timing: at one phase
a fast transit puts one demonstration centimetres ahead of another along the path, which is
not the situation's doing): 4.1 / 2.2 / 3.0 / 3.6; starting from the phase-aligned mean of the
demonstrations instead of the GMR mean: 1.6 / 1.6 / 2.8 / 1.3; the covariances shrunk to the
unexplained share: 1.0 / 1.0 / 2.2 / 2.0; the gains smoothed along the phase (:data:`SMOOTH`;
without it the shipped pick-and-place turned the tool 4.9 deg within one of 200 steps):
1.1 / 1.1 / 2.4 / 2.0. With 24 demonstrations instead of 6 (gains on the
full residual) the paths are within 1.0-1.8 mm: what remains is estimation from few
demonstrations. On the shipped pick-and-place scene (leave-one-out, 9 demonstrations) the path
error went from 4.88 mm median (7.53 worst) to 1.80 (2.30); the door scene has one frame and is
unchanged.

Tried and rejected (same measurement, 2 seeds): conditioning each Gaussian of the mixture on the
other frames' origins, relative rotations or axes in the joint Gaussian (GMR on time and
context): 6 demonstrations cannot determine a full gain matrix, start/end errors grew to
16-700 mm; the same inside EM: EM then splits the transit into one Gaussian per demonstration
and does not converge; per-phase full-matrix gains on the relative rotation for orientation:
orientation ends 10-80 deg.

Explainable: :meth:`FrameContext.summary` (``model.report["context_explained"]``) says per
frame how much of its spread the other frames explain and over which phases; the leave-one-out
choice of the frames followed is made with a parsimony margin (:data:`PARSIMONY`). Cost: one
pass over the demonstrations after EM, tens to hundreds of ms per frame; all but the offset
depends on the demonstrations only, so it is remembered
(:func:`~flexauto.pbd.context_estimate.estimate`) and the held-out
choice of the Gaussian count, which fits every fold for every count, estimates each fold once
(a 6-demonstration ``place`` task: fit and validate 7.7 -> 4.0 s CPU; the pick-and-place
set 3.0 -> 2.0 s; the models are the same bit for bit).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexauto.geometry import qmatrix
from flexauto.pbd.anchors import RADIUS, anchors, tool_vectors
from flexauto.pbd.context_estimate import MEMO as _MEMO  # noqa: F401 (tests clear it here)
from flexauto.pbd.context_estimate import MEMO_SIZE as MEMO_SIZE
from flexauto.pbd.context_estimate import EstimateSettings, estimate
from flexauto.pbd.frames import TaskFrame

__all__ = ["GRID", "RADIUS", "FrameContext", "anchors"]

# (RADIUS, anchors and tool_vectors: flexauto/pbd/anchors.py; the data-only estimate, _MEMO
# and MEMO_SIZE: flexauto/pbd/context_estimate.py; the fits: flexauto/pbd/ridge_loo.py.)
# The settings below are read at every fit, so setting one on this module takes effect.
GRID = 101  # phases at which the gains are estimated (interpolated between)
PARSIMONY = 0.2  # a frame more must lower the leave-one-out error by more than 20 %
SLOW = 0.05  # [m per unit phase] below this speed timing does not matter (see across_path)
SMOOTH = 0.02  # [phase] standard deviation of the smoothing of gains along the phase
KEEP = 0.02  # smallest share of a frame's covariance the conditioning keeps
INTERCEPT_REG = 0.01  # ridge on the fits' intercept, relative to one demonstration's weight
ALONG_REG = 100.0  # ... plus this along the mean motion, where it would move the timing
_STRENGTHS = np.r_[np.logspace(-6.0, 2.0, 17), np.inf]  # ridge, relative to the mean eigenvalue


def _settings() -> EstimateSettings:
    """This module's settings as they are now (for :func:`estimate` and its memo's key)."""
    return EstimateSettings(GRID, PARSIMONY, SLOW, SMOOTH, INTERCEPT_REG, ALONG_REG, _STRENGTHS)


@dataclass(frozen=True, eq=False)
class FrameContext:
    """Gains of every frame's local tool pose on the other frames' anchors (see the module).

    Attributes:
        phase: Phases of the gains.  # (S,)
        anchor_mean: Mean anchors of the demonstrations, per frame.  # (P, 3, m)
        gains: ``β`` per frame, phase, tool vector (position, 3 axes) and anchor.  # (P, S, 4, m)
        explained: Share of the across-demonstration spread (across the path) of the tool
            position and axes that the gains predict for a left-out demonstration, per frame
            and phase.  # (P, S, 2)
        offset: The demonstrations' mean tool vectors at each phase, plus the fits'
            intercepts (smoothed as the gains), minus those of the GMR mean, per frame: the
            conditioned mean starts from the phase-aligned mean of the demonstrations.
            # (P, S, 4, 3)
    """

    phase: np.ndarray
    anchor_mean: np.ndarray
    gains: np.ndarray
    explained: np.ndarray
    offset: np.ndarray

    @classmethod
    def fit(
        cls,
        data: np.ndarray,
        demo_ids: np.ndarray,
        frames: Sequence[Sequence[TaskFrame]],
        regressed: np.ndarray | None = None,
    ) -> FrameContext | None:
        """Estimate the gains from the training data.

        Args:
            data: Training points seen from each frame, time first, pose next.  # (P, N, A)
            demo_ids: Demonstration index of every point.  # (N,)
            frames: Every demonstration's frames, in model order.
            regressed: The GMR mean at the phases ``linspace(0, 1, GRID)`` per frame
                (``offset`` is taken from it); ``None``: no offset.  # (P, GRID, A)

        Returns:
            The context, or ``None`` with one frame or fewer than 3 demonstrations (nothing to
            condition on, or no demonstration to leave out).
        """
        X = np.asarray(data, dtype=float)
        ids = np.asarray(demo_ids, dtype=int)
        P, D = X.shape[0], len(frames)
        if P < 2 or D < 3:
            return None
        est = estimate(X, ids, frames, _settings())
        offsets = [
            np.zeros_like(v) if regressed is None else v - tool_vectors(regressed[j])
            for j, v in enumerate(est.vbar)
        ]
        return cls(
            est.phase.copy(), est.anchor_mean.copy(), est.gains.copy(), est.explained.copy(),
            np.stack(offsets) + est.intercepts,
        )  # fmt: skip

    def condition(
        self,
        frames: Sequence[TaskFrame],
        j: int,
        t: np.ndarray,
        mu: np.ndarray,
        sigma: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``j``'s local Gaussians for the situation ``frames``.

        The means move by the gains; the position and orientation blocks of the covariance
        shrink to the share of the across-demonstration spread the other frames leave
        unexplained (leave-one-out), at least :data:`KEEP`.

        Args:
            frames: The situation's frames, in model order.
            j: Which frame.
            t: Phases of the means.  # (T,)
            mu: Local means ``[x, y, z, qw, qx, qy, qz, extras...]``.  # (T, A)
            sigma: Local covariances (tangent space: position, rotation, extras).  # (T, d, d)

        Returns:
            The conditioned means ``(T, A)`` and covariances ``(T, d, d)``.
        """
        from scipy.spatial.transform import Rotation  # here: `flexauto --help` loads no scipy

        dc = anchors(frames, j) - self.anchor_mean[j]  # (3, m)
        lerp = _lerp(self.phase, np.asarray(t, dtype=float))
        dv = np.einsum("ri,tvi->tvr", dc, lerp(self.gains[j])) + lerp(self.offset[j])  # (T, 4, 3)
        out = np.array(mu, dtype=float)
        out[:, :3] += dv[:, 0]
        q = out[:, 3:7] / np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
        axes = qmatrix(q) + np.swapaxes(dv[:, 1:], 1, 2) / RADIUS
        U, _, Vt = np.linalg.svd(axes)
        fix = np.ones((t.size, 3))
        fix[:, 2] = np.sign(np.linalg.det(U @ Vt))
        R = (U * fix[:, None, :]) @ Vt  # nearest rotation
        qn = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
        out[:, 3:7] = qn * np.sign(np.sum(qn * q, axis=1, keepdims=True))
        keep = 1.0 - lerp(self.explained[j])  # (T, 2)
        f = np.ones((t.size, sigma.shape[-1]))
        f[:, :3] = np.sqrt(np.maximum(keep[:, :1], KEEP))
        f[:, 3:6] = np.sqrt(np.maximum(keep[:, 1:], KEEP))
        return out, sigma * f[:, :, None] * f[:, None, :]

    def summary(self, names: Sequence[str]) -> dict[str, dict[str, float | None]]:
        """Per frame, the largest share of the position spread the other frames explain, and
        the phase span where it exceeds one half (JSON-ready)."""
        out = {}
        for j, name in enumerate(names):
            e = self.explained[j, :, 0]
            span = self.phase[e > 0.5]
            out[name] = {
                "max_explained": round(float(e.max()), 3),
                "from_phase": round(float(span.min()), 3) if span.size else None,
                "to_phase": round(float(span.max()), 3) if span.size else None,
            }
        return out

    def __repr__(self) -> str:
        P, S, _, m = self.gains.shape
        return f"FrameContext(frames={P}, phases={S}, anchors={m})"


def _lerp(phase: np.ndarray, t: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Linear interpolation of tables ``(S, ...)`` over ``phase (S,)`` at ``t (T,)`` (clamped):
    returns a function ``table -> (T, ...)``."""
    i = np.clip(np.searchsorted(phase, t, side="right") - 1, 0, phase.size - 2)
    w = np.clip((t - phase[i]) / (phase[i + 1] - phase[i]), 0.0, 1.0)

    def at(table: np.ndarray) -> np.ndarray:
        ww = w.reshape(-1, *([1] * (table.ndim - 1)))
        return (1.0 - ww) * table[i] + ww * table[i + 1]

    return at
