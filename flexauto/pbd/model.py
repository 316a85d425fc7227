"""The task model: a Riemannian TP-GMM of pose demonstrations, and its reproduction.

Points are ``[s, x, y, z, qw, qx, qy, qz, extras...]`` with ``s`` the normalised time; every
demonstration is seen from every task frame (``p_local = R_fᵀ (p - b_f)``,
``q_local = q_f* ⊗ q``: :mod:`flexauto.pbd.training_data`, whose ``canonical_sign``,
``demo_ids`` and ``project_demos`` are re-exported here). The tube's covariance factor is
calibrated by :func:`flexauto.pbd.validation.tube_scale`.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexauto.demos.demoset import DemoSet
from flexauto.demos.io import frames_to_json, read_frames_json
from flexauto.errors import PbdError
from flexauto.geometry import SE3, qmatrix
from flexauto.pbd.context import GRID, FrameContext
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.events import TaskEvent, honour_events
from flexauto.pbd.frames import frames_from_poses
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.selection import select_components
from flexauto.pbd.tpgmm import TPGMM
from flexauto.pbd.training_data import canonical_sign, demo_ids, project_demos
from flexauto.pbd.training_data import demo_frames as _demo_frames
from flexauto.pbd.training_data import fold_key as _fold_key
from flexauto.pbd.trajectory import TaskTrajectory, atomic_savez
from flexauto.pbd.validation import FEW_FOR_TUBE, frame_coverage, leave_one_out, thin
from flexauto.pbd.validation import cross_fitted_share as _cross_fitted_share
from flexauto.pbd.validation import tube_scale as _tube_scale

__all__ = [
    "DEFAULT_CANDIDATES",
    "FIT_SAMPLES",
    "TaskModel",
    "canonical_sign",
    "demo_ids",
    "project_demos",
]

DEFAULT_CANDIDATES = (4, 8, 12, 16)
FIT_SAMPLES = 200  # most samples per demonstration the EM sees
_FORMAT = "flexauto.pbd.TaskModel/1"


@dataclass(frozen=True, eq=False)
class TaskModel:
    """A learned task.

    Attributes:
        gmm: The TP-GMM (frames in ``frame_names`` order).
        frame_names: Task frame names.
        extra_names: Extra dimensions after the pose, e.g. ``("grip",)``.
        duration: Mean demonstrated duration [s], the default reproduction duration.
        data: Training data seen from each frame (for figures).  # (P, N, A)
        demo_names: Names of the training demonstrations.
        notes: Warnings for the engineer (EM cap, component search at its end, frames that
            the demonstrations did not move relative to each other).
        report: JSON-ready facts about the fit: estimator, component scores, leave-one-out
            errors per demonstration (after :meth:`validate`).
        context: Each frame's local mean conditioned on where the other frames are
            (:class:`~flexauto.pbd.context.FrameContext`), or ``None``: the plain TP-GMM.
        heldout_fits: The held-out selection's fits of the chosen count, by :func:`_fold_key`
            of the set they were fitted on: :meth:`validate` reuses them for the same
            left-out sets instead of fitting again (EM is deterministic: the same model).
            Not saved.
    """

    gmm: TPGMM
    frame_names: tuple[str, ...]
    extra_names: tuple[str, ...]
    duration: float
    data: np.ndarray
    demo_names: tuple[str, ...]
    notes: tuple[str, ...] = ()
    report: dict = field(default_factory=dict)
    context: FrameContext | None = None
    heldout_fits: Mapping[str, TaskModel] = field(default_factory=dict, repr=False)

    @classmethod
    def fit(
        cls,
        demos: DemoSet,
        components: int | str = "auto",
        candidates: Sequence[int] = DEFAULT_CANDIDATES,
        reg: float = 1e-5,
        progress: Callable[[int, float], None] | None = None,
        estimator: CovarianceEstimator | None = None,
        max_iter: int = 200,
        context: bool = True,
    ) -> TaskModel:
        """Fit a TP-GMM with ``components`` Gaussians, or choose the count on held-out demos.

        Args:
            demos: The preprocessed demonstrations.
            components: Number of Gaussians, or ``"auto"``: the count of ``candidates`` (extended
                when the best is the largest) that best reproduces held-out demonstrations
                (:func:`select_components`).
            candidates: Counts tried by ``"auto"``.
            reg: Covariance regularisation relative to the data variance per dimension.
            progress: Called with ``(count, held-out score [m])`` for every count tried.
            estimator: How local covariances are estimated. ``None`` (the default, what
                ``flexauto learn``, ``flexauto demo``, ``synthesize --scene`` and ``validate``
                use): ``CovarianceEstimator()``, shrinkage by demonstrations and a sensor floor,
                which generalizes from few demonstrations (flexauto/pbd/estimator.py);
                ``CovarianceEstimator.full()``: plain EM as in pbdlib (``learn --estimator
                plain``).
            max_iter: Most EM iterations of the final fit (reaching it is noted).
            context: Condition each frame's local mean on where the other frames are
                (the default; flexauto/pbd/context.py: on the generated family the whole path
                then follows a new situation within 1-3 mm instead of 8-14 mm); ``False``: the
                plain TP-GMM product.
        """
        est = CovarianceEstimator() if estimator is None else estimator
        notes: list[str] = []
        report: dict = {
            "estimator": dataclasses.asdict(est),
            "demo_frames": _demo_frames(demos),
            "context": bool(context),
        }
        k, selection, note, fits = cls._choose_components(
            demos, components, candidates, reg, progress, est, context
        )
        if selection is not None:
            report["selection"] = selection
        if note:
            notes.append(note)
        model = cls._fit_k(demos, k, reg, est, max_iter, context)
        if model.context is not None:
            report["context_explained"] = model.context.summary(model.frame_names)
        g = model.gmm
        if not g.converged:
            notes.append(
                f"EM stopped at its iteration cap ({g.n_iter} iterations) before the "
                "log-likelihood settled; the model may be under-fitted"
            )
        notes += [c.advice() for c in frame_coverage(demos) if c.advice()]
        return dataclasses.replace(model, notes=tuple(notes), report=report, heldout_fits=fits)

    @classmethod
    def _choose_components(
        cls,
        demos: DemoSet,
        components: int | str,
        candidates: Sequence[int],
        reg: float,
        progress: Callable[[int, float], None] | None,
        est: CovarianceEstimator,
        context: bool = True,
    ) -> tuple[int, dict | None, str, dict[str, TaskModel]]:
        """The component count for :meth:`fit`: ``"auto"``: the held-out selection; an
        integer: itself.

        Returns:
            (count, the report's ``selection`` entry or None, a note for the engineer or "",
            the selection's fits of that count by :func:`_fold_key`).

        Raises:
            PbdError: ``components`` is neither a positive integer nor ``"auto"``.
        """
        if components == "auto":
            n_max = max(1, len(demos.demos[0].s) * len(demos) // 10)
            fits: dict[tuple[int, str], TaskModel] = {}

            def fit_fold(d: DemoSet, k: int) -> TaskModel:
                fits[k, _fold_key(d, k, reg, est, context)] = m = cls._fit_k(
                    d, k, reg, est, context=context
                )
                return m

            sel = select_components(demos, fit_fold, candidates, limit=n_max, progress=progress)
            scores: dict = {
                "scores_mm": {str(c): round(1e3 * v, 3) for c, v in sel.scores.items()},
                "folds": [demos.demos[i].name for i in sel.folds],
                "at_range_end": sel.at_range_end,
            }
            kept = {key: m for (k, key), m in fits.items() if k == sel.components}
            return sel.components, scores, sel.note or "", kept
        if isinstance(components, int) and not isinstance(components, bool):
            return components, None, "", {}
        raise PbdError(f"components must be a positive integer or 'auto', got {components!r}")

    @classmethod
    def _fit_k(
        cls,
        demos: DemoSet,
        k: int,
        reg: float,
        est: CovarianceEstimator,
        max_iter: int = 200,
        context: bool = True,
    ) -> TaskModel:
        # Samples of one demonstration are strongly correlated: beyond FIT_SAMPLES per
        # demonstration they add EM time more than information. 100 would cut EM on the
        # pick-and-place set from 186 to 60 iterations at K=24, but moves a grip event of the
        # leave-one-out test (pp_33, K=12) by 7.6 mm: kept at the CLI default, 200.
        demos = thin(demos, -(-max(len(d.s) for d in demos.demos) // FIT_SAMPLES))
        manifold = Manifold.pose(n_extra=len(demos.extra_names))
        data = project_demos(demos, manifold)
        ids = demo_ids(demos)
        gmm = TPGMM.fit(data, manifold, k, reg=reg, max_iter=max_iter, estimator=est, demo_ids=ids)
        ctx = None
        if context:
            frames = [frames_from_poses(d.frames, demos.frame_names) for d in demos.demos]
            regressed = gmm.regress(np.linspace(0.0, 1.0, GRID))[0]
            ctx = FrameContext.fit(data, ids, frames, regressed)
        return cls(
            gmm, demos.frame_names, demos.extra_names, demos.mean_duration, data,
            tuple(d.name for d in demos.demos), context=ctx,
        )  # fmt: skip

    def validate(self, demos: DemoSet, every: int = 4) -> TaskModel:
        """Leave-one-demonstration-out errors (same count and estimator) added to the report.

        The folds are fitted on every ``every``-th sample (:func:`thin`), the comparison is
        with the full demonstration.

        Returns:
            A copy whose ``report["heldout"]`` lists per demonstration the start/end errors
            [mm, deg], path error [mm] and tube fraction, and ``report["tube"]`` the fraction of
            all held-out points inside the 2σ tube before calibration, and
            ``report["tube_scale"]`` the covariance factor :meth:`reproduce` applies: the one
            that puts 82.5 % (:data:`CALIBRATION_LEVEL`) of the held-out points inside the
            tube's 82.5 % Mahalanobis quantile (3 degrees of freedom), so that a Gaussian
            spread of that size puts 95.45 % inside the 2σ tube. Calibrated on the bulk, not
            on the 95 % tail: the folds are fitted on one demonstration fewer, and their worst
            points (a fold whose gains on the other frames come from 5 demonstrations) miss by
            more than the model fitted on all of them misses a new demonstration.

            How the level was chosen, the table and what was tried and rejected: the module
            docstring of :mod:`flexauto.pbd.validation` (tube calibration).
            ``report["tube_calibrated"]`` is the held-out fraction inside the calibrated tube,
            each demonstration judged by the scale calibrated on the others
            (:func:`_cross_fitted_share`): the folds' own consistency, which is what ``learn``
            can measure without new demonstrations. It reads below the new demonstrations'
            share (the folds are fitted and calibrated on one demonstration fewer): door
            88.0 %, pick and place 90.6 %, family seeds 0-2 89.6-93.0 %.
        """
        if len(demos) < 2:
            return self
        est_d = self.report.get("estimator")
        est = CovarianceEstimator(**est_d) if est_d else CovarianceEstimator()
        k = self.n_components
        small = thin(demos, every)
        ctx = bool(self.report.get("context", self.context is not None))

        def fit(d: DemoSet) -> TaskModel:
            done = self.heldout_fits and self.heldout_fits.get(_fold_key(d, k, 1e-5, est, ctx))
            return done or self._fit_k(d, k, 1e-5, est, context=ctx)

        res = leave_one_out(demos, fit, fit_on=small)
        report = dict(self.report)
        report["heldout"] = [r.as_dict() for r in res]
        report["tube"] = round(float(np.mean([r.tube for r in res])), 4)
        dist = [np.asarray(r.distances) for r in res]
        report["tube_scale"] = round(_tube_scale(dist), 4)
        report["tube_calibrated"] = round(_cross_fitted_share(dist), 4)
        notes = self.notes
        if len(demos) < FEW_FOR_TUBE:
            notes += (
                f"with {len(demos)} demonstrations the tube is calibrated on models fitted on "
                f"{len(demos) - 1}, which miss by much more than the model of all {len(demos)}: "
                f"its width is unreliable (with 4 demonstrations most generated tasks' tubes "
                f"came out too wide); show the task at least {FEW_FOR_TUBE} times for a "
                "calibrated tube",
            )
        return dataclasses.replace(self, report=report, notes=notes)

    @property
    def tube_scale(self) -> float:
        """Factor on the reproduced covariance, calibrated by :meth:`validate` (else 1)."""
        return float(self.report.get("tube_scale", 1.0))

    @property
    def n_components(self) -> int:
        return self.gmm.n_components

    def importance(self) -> np.ndarray:
        """How invariant each component is in each frame, normalised over frames.  # (K, P)

        ``det(Σ_pose)^(-1/6)`` of the position-and-rotation block, i.e. the inverse geometric
        mean standard deviation; 1 for a frame means the motion is fixed in that frame.
        """
        cov = self.gmm.covariances[:, :, 1:7, 1:7]  # (P, K, 6, 6)
        prec = np.exp(-np.linalg.slogdet(cov)[1] / 6.0).T  # (K, P)
        return prec / prec.sum(axis=1, keepdims=True)

    def spread(self) -> tuple[np.ndarray, np.ndarray]:
        """RMS position [m] and rotation [rad] standard deviation per component and frame.

        Returns:
            Two ``(K, P)`` arrays.
        """
        c = self.gmm.covariances
        pos = np.sqrt(np.trace(c[:, :, 1:4, 1:4], axis1=-2, axis2=-1) / 3.0).T
        rot = 2.0 * np.sqrt(np.trace(c[:, :, 4:7, 4:7], axis1=-2, axis2=-1) / 3.0).T
        return pos, rot

    def reproduce(
        self,
        frames: Mapping[str, SE3] | str | Path,
        samples: int = 200,
        duration: float | None = None,
        events: Sequence[TaskEvent] = (),
    ) -> TaskTrajectory:
        """The task trajectory for new frame poses.

        Args:
            frames: Frame poses (world) by name, or a ``frames.json`` path.
            samples: Time steps ``T``.
            duration: Total duration [s]; default the mean demonstrated duration.
            events: The task's declared events (``task.toml`` ``[[task.events]]``): the tcp
                stands at each one's pose while the grip changes there
                (:func:`flexauto.pbd.events.honour_events`).

        Raises:
            PbdError: Bad ``samples`` / ``duration``, or events the grip does not show.
        """
        poses = read_frames_json(frames) if isinstance(frames, str | Path) else dict(frames)
        if samples < 2:
            raise PbdError(f"samples={samples}: need at least 2 time steps")
        dur = self.duration if duration is None else float(duration)
        if not dur > 0:
            raise PbdError(f"duration={duration}: must be positive [s]")
        s = np.linspace(0.0, 1.0, samples)
        tf = frames_from_poses(poses, self.frame_names)
        ctx = self.context
        cond = None if ctx is None else (lambda j, mu, sig: ctx.condition(tf, j, s, mu, sig))
        mu, sigma, _, _ = self.gmm.reproduce(tf, s, condition=cond)
        q = canonical_sign(mu[:, 3:7] / np.linalg.norm(mu[:, 3:7], axis=1, keepdims=True))
        J = np.zeros((samples, 6, sigma.shape[-1]))
        J[:, :3, :3] = np.eye(3)
        J[:, 3:, 3:6] = 2.0 * qmatrix(q)
        cov = self.tube_scale * (J @ sigma @ np.swapaxes(J, -1, -2))
        extras = {n: mu[:, 7 + i] for i, n in enumerate(self.extra_names)}
        ext_var = {n: sigma[:, 6 + i, 6 + i] for i, n in enumerate(self.extra_names)}
        traj = TaskTrajectory(
            t=s * dur,
            position=mu[:, :3],
            quaternion=q,
            covariance=0.5 * (cov + np.swapaxes(cov, -1, -2)),
            extras=extras,
            extras_variance=ext_var,
            frames_json=frames_to_json({n: poses[n] for n in self.frame_names}),
        )
        return honour_events(traj, events, poses) if events else traj

    def save(self, path: str | Path) -> Path:
        """Write the model as ``.npz`` atomically."""
        g = self.gmm
        meta = {
            "format": _FORMAT,
            "kinds": g.manifold.kinds,
            "sizes": g.manifold.sizes,
            "frame_names": self.frame_names,
            "extra_names": self.extra_names,
            "demo_names": self.demo_names,
            "duration": self.duration,
            "log_likelihood": g.log_likelihood,
            "n_iter": g.n_iter,
            "n_samples": g.n_samples,
            "converged": g.converged,
            "n_demos": g.n_demos,
            "notes": list(self.notes),
            "report": self.report,
        }
        ctx = self.context
        fields = () if ctx is None else dataclasses.fields(ctx)  # as pbd.model_file reads them
        extra = {f"context_{f.name}": getattr(ctx, f.name) for f in fields}
        return atomic_savez(
            path, meta=np.array(json.dumps(meta)), priors=g.priors, means=g.means,
            covariances=g.covariances, data=self.data, **extra,
        )  # fmt: skip

    @classmethod
    def load(cls, path: str | Path) -> TaskModel:
        """Read a model written by :meth:`save`.

        Raises:
            PbdError: Anything :func:`flexauto.pbd.model_file.read_model` refuses.
        """
        from flexauto.pbd.model_file import read_model

        f = read_model(path)
        meta = f.meta
        gmm = TPGMM(
            f.manifold, f.priors, f.means, f.covariances,
            float(meta["log_likelihood"]), int(meta["n_iter"]), int(meta["n_samples"]),
            bool(meta.get("converged", True)), int(meta.get("n_demos", 0) or 0),
        )  # fmt: skip
        notes = meta.get("notes", [])
        report = meta.get("report", {})
        return cls(
            gmm, tuple(meta["frame_names"]), tuple(meta["extra_names"]),
            float(meta["duration"]), f.data, tuple(str(n) for n in meta["demo_names"]),
            tuple(str(n) for n in notes) if isinstance(notes, list) else (),
            report if isinstance(report, dict) else {},
            None if f.context is None else FrameContext(*f.context),
        )  # fmt: skip

    def __repr__(self) -> str:
        return (
            f"TaskModel(components={self.n_components}, frames={list(self.frame_names)}, "
            f"extras={list(self.extra_names)}, demos={len(self.demo_names)}, "
            f"duration={self.duration:.2f} s, log_likelihood={self.gmm.log_likelihood:.6g})"
        )
