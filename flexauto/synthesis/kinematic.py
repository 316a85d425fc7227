"""The kinematic and static stage: every sampled pose reached on one continuous branch, and
the static torques (gravity + task wrench) within each joint's peak torque.

For each start (the nearest seed-table samples of the first waypoint), the solver converges at
the first waypoint and then follows the task along all waypoints, warm-started from the
previous solution — the velocity-level inverse kinematics of the paper's Section II-C with
damped least squares, iterated to convergence at every waypoint; a minimal-norm step keeps
the branch. A branch is lost when a waypoint is not reached within 0.1 mm / 0.1 deg or a joint
jumps by more than ``max_jump`` between neighbouring waypoints. A complete branch with a
joint inside the run's limit margin at a waypoint (``assembly.limit_margin.CLIK_MARGIN``: the
controller's CLIK clips its reference there and its start-up IK solves inside it, so the run
could not follow that branch) is passed over, as one over the static torques is: what the
stage keeps, the run can track. The first branch that passes the kinematic, margin and
static tests is kept; with the collision stage given (synthesis and
``check``), the first that passes it too: a candidate whose first branch collides while
another start's branch is free is not eliminated.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from flexauto.assembly.arm import press_depth
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.limit_margin import CLIK_MARGIN, limit_margin, margin_depth
from flexauto.errors import ControlError
from flexauto.synthesis.candidate import Candidate, CandidateArm, Elimination, StageOutcome
from flexauto.synthesis.collision import CollisionStage
from flexauto.synthesis.ik import IKResult, IKSolver
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.twins import twin_seed

__all__ = ["BranchResult", "KinematicStaticStage", "static_torques", "track_path"]


@dataclass(frozen=True)
class BranchResult:
    """One branch followed along the waypoints.

    Attributes:
        q: Arm positions at the waypoints reached so far [rad].  # (k, n)
        complete: Whether every waypoint was reached.
        failure: Why it stopped (empty when complete).
        failed_step: Trajectory step where it stopped (-1 when complete).
    """

    q: np.ndarray
    complete: bool
    failure: str
    failed_step: int


def _miss(task: SynthesisTask, step: int, res: IKResult) -> str:
    return (
        f"pose at t={task.t[step]:.3f} s (step {step}) not reached: "
        f"{res.position_error * 1e3:.2f} mm / {np.rad2deg(res.rotation_error):.3f} deg left"
    )


def track_path(
    ik: IKSolver, task: SynthesisTask, q_start: np.ndarray, max_jump: float = 0.35
) -> BranchResult:
    """Follow the task's waypoints from arm positions ``q_start`` (first waypoint first).

    Args:
        ik: The solver of the candidate.
        task: The task.
        q_start: Arm start [rad].  # (n,)
        max_jump: Largest joint change between neighbouring waypoints [rad].
    """
    closed = _closed(task)
    out: list[np.ndarray] = []
    q = np.asarray(q_start, dtype=float)
    for i, step in enumerate(task.waypoint_indices):
        res = ik.solve(
            task.pose(step), q, bool(closed[step]), max_iter=100 if i == 0 else 25, precision=0.01
        )
        if not res.success:
            return BranchResult(np.array(out), False, _miss(task, step, res), int(step))
        if i > 0:
            jump = np.abs(res.q - q)
            j = int(np.argmax(jump))
            if jump[j] > max_jump:
                return BranchResult(
                    np.array(out), False,
                    f"branch not continuous at t={task.t[step]:.3f} s: joint "
                    f"{ik.arm.names[j]} jumps {jump[j]:.3f} rad", int(step),
                )  # fmt: skip
        q = res.q
        out.append(q)
    return BranchResult(np.array(out), True, "", -1)


def _closed(task: SynthesisTask) -> np.ndarray:
    if task.grip is None:
        return np.zeros(task.n_steps, dtype=bool)
    return task.grip > 0.5


def static_torques(
    arm: CandidateArm,
    task: SynthesisTask,
    q_full: np.ndarray,
    step: int,
    data: pin.Data | None = None,
) -> np.ndarray:
    """Arm torques that hold ``q_full`` against gravity and the task wrench at ``step`` [N m].

    ``τ = g(q) + Jᵀ F`` with ``F`` the wrench the tool exerts (world axes, at the tcp).  # (n,)
    """
    model = arm.robot.model
    data = data or model.createData()
    g = pin.computeGeneralizedGravity(model, data, q_full)
    J = pin.computeFrameJacobian(model, data, q_full, arm.robot.tcp_frame, pin.LOCAL_WORLD_ALIGNED)
    J = J.reshape(6, -1)  # (6, nv): pinocchio gives (6,) when nv = 1
    F = task.world_wrench(step, data.oMf[arm.robot.tcp_frame].rotation)
    return (g + J.T @ F)[arm.arm]


class KinematicStaticStage:
    """IK along the path (seeded multi-start, continuous branch) and static torques.

    Args:
        starts: Seeds tried at the first waypoint.
        table_size: Forward-kinematics samples in each candidate's seed table.
        max_jump: Largest joint change between neighbouring waypoints [rad].
        margin: ``(cap, fraction)`` of the limit margin a kept branch stays out of
            (:func:`~flexauto.assembly.limit_margin.limit_margin`; the run's CLIK margin).
        collision: The collision stage, or None. Given, a branch is kept only if it passes
            that stage too: when the first complete branch within the static torques collides,
            the later ones are judged (a waypoint's configuration that collides rules one
            out at once, else the full verdict); when every one collides, the candidate is
            eliminated at ``collision`` with the first one's reason (what the collision stage
            says without this test).
    """

    name = "kinematic+static"

    def __init__(
        self,
        starts: int = 12,
        table_size: int = 2048,
        max_jump: float = 0.35,
        collision: CollisionStage | None = None,
        margin: tuple[float, float] = CLIK_MARGIN,
    ) -> None:
        self.starts = starts
        self.table_size = table_size
        self.max_jump = max_jump
        self.margin = margin
        self.collision = collision

    def apply(
        self, candidates: list[Candidate], task: SynthesisTask, library: object
    ) -> StageOutcome:
        """Keep the candidates with a feasible branch; store ``q_samples`` and ``q_path``."""
        return StageOutcome.partition(candidates, lambda c: self._one(c, task, library))

    def _one(
        self, cand: Candidate, task: SynthesisTask, library: object
    ) -> Candidate | Elimination:
        assembly = Assembly.from_names(cand.names, library)  # type: ignore[arg-type]
        arm = CandidateArm.for_task(assembly, task)
        try:  # a spring tool must give the task's force within its travel (as the run needs)
            press_depth(assembly, arm.press)
        except ControlError as exc:
            return Elimination(cand.sequence, self.name, f"static: {exc}")
        seed = twin_seed(cand.names, library)  # type: ignore[arg-type]  # twins share it
        ik = IKSolver(arm, task.free_tool_axis, table_size=self.table_size, seed=seed)
        first = task.pose(int(task.waypoint_indices[0]))
        closed = _closed(task)
        data = arm.robot.model.createData()
        best_kin: BranchResult | None = None
        static_fail = collides = inside = ""
        margin = limit_margin(arm.lower, arm.upper, *self.margin)  # (n,)
        for q0 in ik.seeds(first, self.starts):
            branch = track_path(ik, task, q0, self.max_jump)
            if not branch.complete:
                if best_kin is None or branch.q.shape[0] > best_kin.q.shape[0]:
                    best_kin = branch
                continue
            bad = _margin_reason(arm, task, branch.q, margin)
            if bad:
                inside = inside or bad
                continue
            q_path = arm.full_path(branch.q, closed[task.waypoint_indices])
            where = np.searchsorted(task.waypoint_indices, task.sample_indices)
            q_samples = q_path[where]
            bad = self._static(arm, task, q_samples, data)
            if bad:
                static_fail = static_fail or bad
                continue
            kept = replace(cand, q_samples=q_samples, q_path=q_path)
            if self.collision is None:
                return kept
            if collides and self.collision.waypoints_collide(kept, task, library):
                continue  # another branch that collides: its reason is not needed
            hit = self.collision.check(kept, task, library)
            if not hit:
                return kept
            collides = collides or hit
        if collides:
            return Elimination(cand.sequence, "collision", collides)
        if static_fail:
            return Elimination(cand.sequence, self.name, static_fail)
        if inside:
            return Elimination(cand.sequence, self.name, inside)
        reason = best_kin.failure if best_kin is not None else "no seed"
        return Elimination(cand.sequence, self.name, f"{reason} (best of {self.starts} starts)")

    def _static(
        self, arm: CandidateArm, task: SynthesisTask, q_samples: np.ndarray, data: pin.Data
    ) -> str:
        for step, q in zip(task.sample_indices, q_samples, strict=True):
            tau = static_torques(arm, task, q, int(step), data)
            ratio = np.abs(tau) / arm.peak_torque
            j = int(np.argmax(ratio))
            if ratio[j] > 1.0:
                return (
                    f"static torque at t={task.t[step]:.3f} s: joint {arm.names[j]} needs "
                    f"{abs(tau[j]):.2f} N m > peak {arm.peak_torque[j]:.2f} N m"
                )
        return ""


def _margin_reason(
    arm: CandidateArm, task: SynthesisTask, q: np.ndarray, margin: np.ndarray
) -> str:
    """Where branch ``q`` (arm positions at the waypoints, (k, n)) first has a joint inside the
    limit ``margin`` (n,), named; empty when it keeps out of it everywhere."""
    depth = margin_depth(q, arm.lower, arm.upper, margin)  # (k, n); > 0: inside
    if not (depth > 0).any():
        return ""
    i, j = np.unravel_index(int(np.argmax(depth > 0)), depth.shape)
    step = int(task.waypoint_indices[i])
    return (
        f"branch within the run's limit margin at t={task.t[step]:.3f} s (step {step}): joint "
        f"{arm.names[j]} at {q[i, j]:.4g}, inside the margin {margin[j]:.3g} of its range "
        f"[{arm.lower[j]:.4g}, {arm.upper[j]:.4g}] that the controller keeps out of"
    )
