"""Joint trajectory and time-optimal scaling (toppra).

The IK waypoints of the arm joints are parameterised by the task's own time, which is smooth
through the stops where the tool reverses; when toppra reports that parameterisation
uncontrollable (``q'(s) ~ 0`` where the task starts and ends at rest, toppra #183, #226), by
their joint-space length plus a small multiple of the task time (``ds = |dq| + 0.05 rad/s dt``).
The waypoints are splined with zero end slopes and scaled with toppra's reachability
algorithm (``seidel`` solver) under joint velocity, acceleration and torque
limits -- the limits the run enforces (:func:`enforced_limits`: the arm model's velocity and
torque fractions), so the ranked duration is the duration that runs. Torques come from the
pinocchio model (RNEA with rotor inertia), with Coulomb friction
(toppra's dry-friction term ``sign(q'(s)) τ_c``) and the task wrench ``Jᵀ F`` in the custom
term. Viscous friction does not fit the convex form (toppra #32): a first solve gives ``ṡ(s)``,
the viscous torque ``B q'(s) ṡ(s)`` is added to the custom term and the problem is solved
again. The result is sampled at ``dt`` and checked against the exact limits; on a violation
(the constraints hold at the grid points only) the limits given to toppra are tightened by the
ratio of the violation and it is solved again.

A joint whose module data give no velocity limit (``inf``: timor's default, the geometric
primitive modules' prismatic J1) is bounded through the others (the torques its motion asks of
them) where they bound it. Where nothing does -- toppra's ``ṡ`` sits at its own cap
(:data:`SD_CAP`, the path run thousands of times faster than the task) while such a joint
moves -- the time law would be a jump, so that joint is held to its own peak speed at the
task's own timing and the path is scaled again (:func:`task_speeds`; the candidate's metrics
name those joints under ``task_speed_joints``). Arms whose limits are all finite never take this
branch.

Where the path stands still (a hold: no arm joint or finger moves by more than :data:`STILL`
between waypoints, as a person's hand waits before a grasp) it carries no path length, so the
time-optimal law passes it in no time and the task's time jumps over it (``task_time``: the run
follows the same poses); a coordinate that moves by no more over the whole path (IK noise of a
joint the task does not move) is held at its value. toppra found both uncontrollable
(``q'(s) = 0``); paths without either scale as before, bit for bit (:func:`_still`).

A path that presses nearer a singularity of the controller's tcp Jacobian than
:data:`~flexauto.synthesis.singular_margin.SINGULAR_FLOOR` is refused after the scaling
(:mod:`flexauto.synthesis.singular_margin`: the run presses millimetres off the ranked path,
and there that changes the joint motion beyond the limits); the candidate's metrics keep the
smallest value met while pressing (``pressing_sigma_min``).
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pinocchio as pin  # noqa: F401  (tests patch timing.pin.rnea)

from flexauto.assembly.arm import VELOCITY_FRACTION
from flexauto.assembly.assembly import Assembly
from flexauto.synthesis.candidate import Candidate, CandidateArm, Elimination, StageOutcome
from flexauto.synthesis.singular_margin import pressing_sigma, singular_failure
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing_limits import (
    REST_SPEED,
    enforced_limits,
    joint_torques,
    limit_ratio,
    moving_sign,
)
from flexauto.synthesis.timing_path import STILL  # noqa: F401  (re-exported: tests use it)
from flexauto.synthesis.timing_path import PathProblem as _Problem
from flexauto.synthesis.timing_path import pad_arm as _pad  # noqa: F401  (tests use it)
from flexauto.synthesis.timing_path import still_path as _still  # noqa: F401  (tests use it)

__all__ = [
    "REST_SPEED",
    "TimeScalingStage",
    "enforced_limits",
    "joint_torques",
    "limit_ratio",
    "moving_sign",
]

# An infeasible scaling is a result reported per candidate; toppra's own warnings are noise here.
logging.getLogger("toppra").setLevel(logging.ERROR)

_FIRST_MARGIN = 0.97  # fraction of each limit given to toppra at first
_ATTEMPTS = 4  # solves with tightened limits before giving up
# Path parameters tried in turn: task time (0), then joint length + 0.05 rad/s x task time.
_PARAMETERS = (0.0, 0.05)
# toppra's own ceiling on the path speed ṡ (its seidel solver caps ṡ² at 1e8): where the
# solution sits there, no limit of the data bounded it.
SD_CAP = 1e4


def task_speeds(arm: CandidateArm, task: SynthesisTask, q_path: np.ndarray) -> np.ndarray:
    """Each arm joint's peak speed along the joint path at the task's own timing (the clamped
    spline through the waypoints over task time) [rad/s, m/s].  # (n,)"""
    prob = _Problem(arm, task, q_path, 0.0)
    return np.abs(prob.arm_path(prob.grid, 1)).max(axis=0) / VELOCITY_FRACTION


def _unbounded(prob: _Problem, grid: np.ndarray, sd: np.ndarray, peak: np.ndarray) -> np.ndarray:
    """Joints without a velocity limit that the scaling ``(grid, sd)`` moves, at toppra's cap
    ``SD_CAP`` (nothing of the data bounded it), faster than their peak speed ``peak`` at the
    task's own timing.  # (n,) bool"""
    at_cap = sd >= 0.999 * SD_CAP
    if not at_cap.any():
        return np.zeros(prob.arm.n, dtype=bool)
    speed = np.abs(prob.arm_path(grid[at_cap], 1)) * sd[at_cap, None]  # (m, n)
    fast = (speed > VELOCITY_FRACTION * peak[None, :]) & (speed > REST_SPEED)
    return fast.any(axis=0) & ~np.isfinite(prob.velocity)


class TimeScalingStage:
    """Time-optimal scaling of the joint path; infeasible scaling eliminates the candidate.

    Args:
        dt: Sampling period of the joint trajectory [s].
    """

    name = "time scaling"

    def __init__(self, dt: float = 0.004) -> None:
        self.dt = dt

    def apply(
        self, candidates: list[Candidate], task: SynthesisTask, library: object
    ) -> StageOutcome:
        """Keep the candidates with a feasible scaling; store ``trajectory`` and ``duration``."""
        return StageOutcome.partition(candidates, lambda c: self.scale(c, task, library))

    def scale(
        self, cand: Candidate, task: SynthesisTask, library: object
    ) -> Candidate | Elimination:
        """The time-scaled trajectory of one candidate, or why there is none."""
        assert cand.q_path is not None, "the kinematic stage runs first"
        arm = CandidateArm.for_task(Assembly.from_names(cand.names, library), task)  # type: ignore[arg-type]
        why, velocity, peak = "", arm.velocity.copy(), None
        blends = list(_PARAMETERS)
        while blends:
            prob = _Problem(arm, task, cand.q_path, blends[0], velocity)
            result = self._scale(prob, arm)
            if isinstance(result, str):
                why = why or result
                blends.pop(0)
                continue
            traj, margin, (grid, sd) = result
            if peak is None and not np.isfinite(velocity).all():
                peak = task_speeds(arm, task, cand.q_path)
            free = np.zeros(arm.n, dtype=bool) if peak is None else _unbounded(prob, grid, sd, peak)
            if free.any():  # nothing bounds these joints: hold them to the task's own speed
                velocity = np.where(free, np.maximum(peak, REST_SPEED), velocity)  # type: ignore[arg-type]
                continue
            metrics = dict(cand.metrics, duration=float(traj["t"][-1]), margin=margin)
            sigma = pressing_sigma(arm, task, traj)
            if sigma is not None:
                metrics["pressing_sigma_min"] = sigma[0]
            if singular_failure(sigma):
                return Elimination(cand.sequence, self.name, singular_failure(sigma))
            taken = np.isfinite(velocity) & ~np.isfinite(arm.velocity)
            held = [name for name, t in zip(arm.names, taken, strict=True) if t]
            if held:
                metrics["task_speed_joints"] = held
            return replace(cand, trajectory=traj, metrics=metrics)
        return Elimination(cand.sequence, self.name, why)

    def _scale(
        self, prob: _Problem, arm: CandidateArm
    ) -> tuple[dict[str, np.ndarray], float, tuple[np.ndarray, np.ndarray]] | str:
        """The sampled trajectory, the limit fraction used and toppra's ``(grid, ṡ)``, or
        why there is none."""
        why, margin = "", _FIRST_MARGIN
        for _ in range(_ATTEMPTS):
            prob.sd_prev = None
            first = prob.solve(margin)
            if first is None:
                return "no time scaling meets the velocity, acceleration and torque limits"
            prob.sd_prev = first
            second = prob.solve(margin)
            if second is None:
                return "no time scaling meets the torque limits with viscous friction"
            traj = prob.sample(*second, self.dt)
            ratio, why = limit_ratio(arm, traj, prob.velocity)
            if ratio <= 1.0:
                return traj, margin, second
            margin *= 0.98 / ratio  # between grid points the limits were exceeded: tighten
        return why
