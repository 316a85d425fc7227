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
as four vectors (the tool position and its three axes scaled to :data:`RADIUS`), and each vector
at phase ``s`` as the across-demonstration mean plus ``Σ_i β_i(s) (a_i - ā_i)``, where ``a_i`` are
the other frames' origins and axis tips (:func:`anchors`) seen from that frame, and ``β_i(s)``
are scalars (the same for the three coordinates: a rigid attachment). With ``m = 4`` anchors per
other frame this is ``m`` unknowns per vector and phase, from three equations per demonstration.
The gains are ridge estimates whose strength is chosen per phase by leave-one-demonstration-out
error, as is the subset of other frames a vector follows (none, no gain, is a candidate, so a
frame-fixed piece, where the other frames explain nothing, is left alone). The residuals count
only across the path (:func:`_across_path`): timing differences between demonstrations are not
the situation's doing. Each fit has an intercept too (a correction ``c0(s)`` of the
demonstrations' mean, see :func:`_ridge_fit`), because the plain mean is not the centre of a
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
transit, by an amount that depends on the robot and its time law. On today's best robot the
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
(a candidate of :func:`_ridge_loo` beside the frames, counted as two frames in the parsimony order)
was rejected on the family: with 5 demonstrations of ``place`` (4 Gaussians, seeds 0-5, 8 new
situations each) the worst path was 8.2 mm and the worst start/end 6.3 mm, against 3.7 mm and 2.0
mm with the intercept everywhere, and the held-out folds (fitted on 5 of 6) then misjudge the tube.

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
depends on the demonstrations only, so it is remembered (:func:`_estimate`) and the held-out
choice of the Gaussian count, which fits every fold for every count, estimates each fold once
(a 6-demonstration ``place`` task: fit and validate 7.7 -> 4.0 s CPU; the pick-and-place
set 3.0 -> 2.0 s; the models are the same bit for bit).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flexauto.geometry import qmatrix
from flexauto.pbd.frames import TaskFrame

__all__ = ["GRID", "RADIUS", "FrameContext", "anchors"]

RADIUS = 0.1  # [m] axis tips of frames and tool: makes the gains of axes and origins alike
GRID = 101  # phases at which the gains are estimated (interpolated between)
PARSIMONY = 0.2  # a frame more must lower the leave-one-out error by more than 20 %
SLOW = 0.05  # [m per unit phase] below this speed timing does not matter (see _across_path)
SMOOTH = 0.02  # [phase] standard deviation of the smoothing of gains along the phase
KEEP = 0.02  # smallest share of a frame's covariance the conditioning keeps
INTERCEPT_REG = 0.01  # ridge on the fits' intercept, relative to one demonstration's weight
ALONG_REG = 100.0  # ... plus this along the mean motion, where it would move the timing
_STRENGTHS = np.r_[np.logspace(-6.0, 2.0, 17), np.inf]  # ridge, relative to the mean eigenvalue


def anchors(frames: Sequence[TaskFrame], j: int) -> np.ndarray:
    """The other frames' origins and axis tips seen from frame ``j``.  # (3, 4 (P - 1))

    For every other frame ``k``: ``A_j⁻¹ (b_k - b_j)`` and ``RADIUS A_j⁻¹ A_k e_i`` (the axis tips
    relative to that origin).
    """
    fj = frames[j]
    cols = []
    for k, fk in enumerate(frames):
        if k == j:
            continue
        cols.append(np.linalg.solve(fj.A, fk.b - fj.b)[:, None])
        cols.append(RADIUS * np.linalg.solve(fj.A, fk.A))
    return np.hstack(cols) if cols else np.zeros((fj.b.size, 0))


def tool_vectors(x: np.ndarray) -> np.ndarray:
    """Position and ``RADIUS`` times the axes of local poses ``[x, y, z, qw, qx, qy, qz, ...]``.

    Shapes: ``(T, A) -> (T, 4, 3)``.
    """
    q = x[:, 3:7] / np.linalg.norm(x[:, 3:7], axis=1, keepdims=True)
    return np.concatenate([x[:, None, :3], RADIUS * np.swapaxes(qmatrix(q), 1, 2)], axis=1)


def _ridge_fit(
    C: np.ndarray, Y: np.ndarray, W: np.ndarray, R0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Ridge gains and an intercept, ``(S, c + 3)``, of ``Y[n, s] ≈ C[n] @ β[s] + c0[s]`` with
    the strength chosen per phase by leave-one-demonstration-out error, and that error ``(S,)``.

    The intercept ``c0`` is the weighted (across-path) mean the centring alone does not give:
    see :data:`INTERCEPT_REG`. It is penalised by ``R0`` (the mean motion's direction, where it
    would trade with the demonstrations' average timing) plus :data:`INTERCEPT_REG`; the gains
    by the ridge strength.

    Args:
        C: Centred anchors per demonstration.  # (D, 3, c)
        Y: Centred vectors per demonstration and phase.  # (D, S, 3)
        W: Weight matrices of the residuals per demonstration and phase.  # (D, S, 3, 3)
        R0: Penalty on the intercept per phase.  # (S, 3, 3)
    """
    D, S, c = Y.shape[0], Y.shape[1], C.shape[2]
    Ca = np.concatenate([C, np.broadcast_to(np.eye(3), (D, 3, 3))], axis=2)  # (D, 3, c + 3)
    WC = np.einsum("nsrq,nqi->nsri", W, Ca)  # (D, S, 3, c + 3)
    A_n = np.einsum("nri,nsrk->nsik", Ca, WC)  # (D, S, c + 3, c + 3)
    b_n = np.einsum("nsri,nsr->nsi", WC, Y)  # (D, S, c + 3)
    A, b = A_n.sum(axis=0), b_n.sum(axis=0)
    unit = np.trace(A[:, :c, :c], axis1=1, axis2=2) / max(c, 1)  # (S,)
    base = np.zeros((S, c + 3, c + 3))
    base[:, c:, c:] = R0 + INTERCEPT_REG * np.eye(3)
    best = np.zeros((S, c + 3))
    best_err = np.full(S, np.inf)
    for lam in _STRENGTHS[:-1] if c else [0.0]:
        reg = base.copy()
        reg[:, :c, :c] += (lam * np.maximum(unit, 1e-300))[:, None, None] * np.eye(c)
        g = np.linalg.solve(A[None] - A_n + reg, (b[None] - b_n)[..., None])[..., 0]  # (D, S, ·)
        r = Y - np.einsum("nri,nsi->nsr", Ca, g)  # each demonstration left out in turn
        err = np.einsum("nsr,nsrq,nsq->s", r, W, r)
        better = err < best_err
        if np.any(better):
            best[better] = np.linalg.solve((A + reg)[better], b[better][..., None])[..., 0]
            best_err = np.where(better, err, best_err)
    return best, best_err


def _ridge_loo(
    C: np.ndarray, Y: np.ndarray, W: np.ndarray, R0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Gains and intercept ``(S, m + 3)`` of ``Y[n, s] ≈ C[n] @ β[s] + c0[s]``, and their
    leave-one-out error ``(S,)``.

    Per phase the other frames (groups of 4 anchors) the vector follows are chosen: every subset
    is fitted (:func:`_ridge_fit`), and the subset with the fewest frames whose
    leave-one-demonstration-out error is within ``PARSIMONY`` of the best wins (no frame at
    all, the intercept alone, is a candidate). With few demonstrations a frame that happened
    to move with the one that matters would otherwise be taken as well.

    Args:
        C: Centred anchors per demonstration.  # (D, 3, m)
        Y: Centred vectors per demonstration and phase.  # (D, S, 3)
        W: Residual weights as in :func:`_ridge_fit`.  # (D, S, 3, 3)
        R0: Intercept penalty as in :func:`_ridge_fit`.  # (S, 3, 3)
    """
    m, S = C.shape[2], Y.shape[1]
    groups = m // 4
    masks = sorted(range(2**groups), key=lambda k: bin(k).count("1"))
    gains, errs = [], []
    for mask in masks:
        cols = [c for g in range(groups) if mask >> g & 1 for c in range(4 * g, 4 * g + 4)]
        full = np.zeros((S, m + 3))
        g, err = _ridge_fit(C[:, :, cols], Y, W, R0)
        full[:, cols], full[:, m:] = g[:, :-3], g[:, -3:]
        gains.append(full)
        errs.append(err)
    E = np.stack(errs)  # (masks, S)
    limit = (1.0 + PARSIMONY) * E.min(axis=0)
    ok = limit[None] >= E
    pick = np.argmax(ok, axis=0)  # the first (fewest frames) within the margin
    s = np.arange(S)
    return np.stack(gains)[pick, s], E[pick, s]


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
        est = _estimate(X, ids, frames)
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


class _Estimate(NamedTuple):
    """What :meth:`FrameContext.fit` estimates from the demonstrations alone (not from the GMR
    mean): the same for every Gaussian count fitted on one set of demonstrations."""

    phase: np.ndarray  # (S,)
    anchor_mean: np.ndarray  # (P, 3, m)
    gains: np.ndarray  # smoothed  # (P, S, 4, m)
    explained: np.ndarray  # smoothed  # (P, S, 2)
    vbar: np.ndarray  # the demonstrations' phase-aligned mean tool vectors  # (P, S, 4, 3)
    intercepts: np.ndarray  # smoothed  # (P, S, 4, 3)


_MEMO: OrderedDict[bytes, _Estimate] = OrderedDict()
MEMO_SIZE = 64  # estimates remembered (tens of kB each)


def _estimate(X: np.ndarray, ids: np.ndarray, frames: Sequence[Sequence[TaskFrame]]) -> _Estimate:
    """The gains, explained shares, mean vectors and intercepts of :meth:`FrameContext.fit`,
    remembered by a digest of the data, ids, frames and this module's settings (read-only
    arrays).

    The held-out choice of the Gaussian count fits every fold for every count, and this part
    does not depend on the count: the pick-and-place set's ``learn`` makes 5 distinct estimates
    for 19 context fits, a 6-demonstration ``place`` task 4 for 13.
    """
    h = hashlib.blake2b(digest_size=20)
    settings = (RADIUS, GRID, PARSIMONY, SLOW, SMOOTH, INTERCEPT_REG, ALONG_REG)
    for a in (
        np.array(settings),
        _STRENGTHS,
        X,
        ids,
        *(np.r_[f.A.ravel(), f.b] for fs in frames for f in fs),
    ):
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    key = h.digest()
    if key in _MEMO:
        _MEMO.move_to_end(key)
        return _MEMO[key]
    P, D = X.shape[0], len(frames)
    s = np.linspace(0.0, 1.0, GRID)
    means, gains, explained, vbars, intercepts = [], [], [], [], []
    for j in range(P):
        V = np.stack([tool_vectors(_at_phases(X[j, ids == n], s)) for n in range(D)])
        dV = np.gradient(V, s, axis=1)  # (D, S, 4, 3)
        W = _across_path(dV)  # (D, S, 4, 3, 3)
        R0 = ALONG_REG * (np.eye(3) - _across_path(dV.mean(axis=0)))  # (S, 4, 3, 3)
        vbars.append(V.mean(axis=0))
        V -= vbars[-1]  # (D, S, 4, 3)
        C = np.stack([anchors(f, j) for f in frames])  # (D, 3, m)
        means.append(C.mean(axis=0))
        C = C - means[-1]
        fits = [_ridge_loo(C, V[:, :, v], W[:, :, v], R0[:, v]) for v in range(4)]
        g = np.stack([g for g, _ in fits], axis=1)  # (S, 4, m + 3)
        gains.append(g[..., :-3])
        intercepts.append(g[..., -3:])
        err = np.stack([e for _, e in fits], axis=1)  # (S, 4)
        tot = np.maximum(np.einsum("nsvr,nsvrq,nsvq->sv", V, W, V), 1e-300)  # (S, 4)
        explained.append(
            np.stack([1 - err[:, 0] / tot[:, 0], 1 - err[:, 1:].sum(1) / tot[:, 1:].sum(1)], 1)
        )
    smooth = _smoother(s)
    est = _Estimate(
        s, np.stack(means), smooth(np.stack(gains)),
        smooth(np.clip(np.stack(explained), 0.0, 1.0)), np.stack(vbars),
        smooth(np.stack(intercepts)),
    )  # fmt: skip
    for a in est:
        a.setflags(write=False)
    _MEMO[key] = est
    while len(_MEMO) > MEMO_SIZE:
        _MEMO.popitem(last=False)
    return est


def _smoother(phase: np.ndarray):
    """Gaussian smoothing along axis 1 (the phases) with a standard deviation of :data:`SMOOTH`
    (edges held): returns a function ``(P, S, ...) -> (P, S, ...)``.

    The leave-one-out choice of strength and frames is made phase by phase; where it switches,
    the gains would step, and the tool's axes with them (a 4-5 deg turn within one of 200 steps
    on the shipped pick-and-place, where the demonstrations turn at most 0.9 deg a step).
    """
    step = float(phase[1] - phase[0])
    half = max(1, int(np.ceil(3.0 * SMOOTH / step)))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) * step / SMOOTH) ** 2)
    k /= k.sum()

    def run(x: np.ndarray) -> np.ndarray:
        pad = np.concatenate([np.repeat(x[:, :1], half, 1), x, np.repeat(x[:, -1:], half, 1)], 1)
        width = 2 * half + 1
        win = [np.tensordot(k, pad[:, i : i + width], axes=(0, 1)) for i in range(x.shape[1])]
        return np.stack(win, axis=1)

    return run


def _lerp(phase: np.ndarray, t: np.ndarray):
    """Linear interpolation of tables ``(S, ...)`` over ``phase (S,)`` at ``t (T,)`` (clamped):
    returns a function ``table -> (T, ...)``."""
    i = np.clip(np.searchsorted(phase, t, side="right") - 1, 0, phase.size - 2)
    w = np.clip((t - phase[i]) / (phase[i + 1] - phase[i]), 0.0, 1.0)

    def at(table: np.ndarray) -> np.ndarray:
        ww = w.reshape(-1, *([1] * (table.ndim - 1)))
        return (1.0 - ww) * table[i] + ww * table[i + 1]

    return at


def _across_path(dV: np.ndarray) -> np.ndarray:
    """Weights that ignore a residual's part along the motion: ``I - v vᵀ / (|v|² + ε²)``.

    Demonstrations differ in timing: at one phase one demonstration is a little ahead of
    another along the path, by up to a few centimetres in a fast transit. That part of the
    spread is timing, not situation, so the gains are fitted to the deviations across the
    path. ``ε`` (:data:`SLOW` [m per unit phase]) keeps slow parts fully weighted.

    Shapes: ``(..., 3) -> (..., 3, 3)``.
    """
    outer = dV[..., :, None] * dV[..., None, :]
    return np.eye(3) - outer / (np.sum(dV * dV, axis=-1)[..., None, None] + SLOW**2)


def _at_phases(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """One demonstration's local points ``(N, 1 + A)`` (time first) linearly interpolated at the
    phases ``s (S,)``, time dropped.  # (S, A)"""
    order = np.argsort(x[:, 0], kind="stable")
    x = x[order]
    return np.stack([np.interp(s, x[:, 0], x[:, c]) for c in range(1, x.shape[1])], axis=1)
