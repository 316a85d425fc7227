"""Feasibility in advance: synthesis' expensive stages for one fixed assembly.

The paper checks new pick/place combinations this way before executing them. Unlike the
synthesis, which stops at a candidate's first failure, this reports every sampled pose: whether
IK reaches it (on the continuous branch when there is one, else from seeded starts), its static
torques, and the first collision along the joint path. A path that passes those also goes
through the time scaling and the MuJoCo dynamics replay, as in synthesis: the report then holds
the duration synthesis would rank and the time-scaled joint trajectory (what ``flexauto run``
runs by default), or the stage that eliminates it. So ``check``, the stages of ``synthesize``
and ``run``'s refusal to run a robot the stages eliminate give one verdict.

A pose reached only with a joint inside the run's limit margin
(:mod:`flexauto.assembly.limit_margin`: the branch's solution is, and no solution of
:data:`RUN_SEEDS` starts within the margin is found) is a problem too: the run's start-up IK
and CLIK keep that margin, so ``flexauto run`` could neither start there nor track through it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.limit_margin import CLIK_MARGIN, limit_margin, margin_depth
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import Candidate, CandidateArm
from flexauto.synthesis.collision import CollisionStage
from flexauto.synthesis.dynamics import DynamicReplayStage
from flexauto.synthesis.ik import IKSolver
from flexauto.synthesis.kinematic import KinematicStaticStage, static_torques
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import TimeScalingStage
from flexauto.synthesis.twins import twin_seed

__all__ = ["RUN_SEEDS", "FeasibilityReport", "PoseCheck", "check_assembly"]

RUN_SEEDS = 24
"""Starts tried for a pose whose branch solution lies inside the run's limit margin (the run's
start planner tries as many seeds)."""


@dataclass(frozen=True)
class PoseCheck:
    """One sampled pose.

    Attributes:
        step: Trajectory step.
        t: Time [s].
        reached: IK within 0.1 mm / 0.1 deg.
        position_error: Remaining error [m].
        rotation_error: Remaining error [rad].
        torque_ratio: Largest |static torque| / peak torque over the arm joints.
        problem: Empty when fine, else why not.
    """

    step: int
    t: float
    reached: bool
    position_error: float
    rotation_error: float
    torque_ratio: float
    problem: str


@dataclass(frozen=True)
class FeasibilityReport:
    """Result of :func:`check_assembly`.

    Attributes:
        assembly: The assembly string.
        poses: One entry per sampled pose.
        branch: Empty if one continuous IK branch passes the kinematic and static stage,
            else why not.
        collision: Empty if the joint path is collision free (or was not checked), else the contact.
        timing: Empty if the time scaling and the dynamics replay pass the collision-free path
            (or it did not get that far), else ``"<stage>: <reason>"``.
        duration: The time-scaled trajectory's duration [s] (what synthesis ranks), or None.
        trajectory: The time-scaled joint trajectory (``t``, ``q``, ``qd``, ``qdd``,
            ``task_time``, ``tau``; as a synthesis' ``best/joint_trajectory.npz``), or None.
    """

    assembly: str
    poses: list[PoseCheck]
    branch: str
    collision: str
    timing: str = ""
    duration: float | None = None
    trajectory: dict[str, np.ndarray] | None = field(default=None, repr=False, compare=False)

    @property
    def feasible(self) -> bool:
        """Every pose fine, a continuous branch, no collision and a time scaling that passes
        the dynamics replay."""
        return (
            not self.branch
            and not self.collision
            and not self.timing
            and all(not p.problem for p in self.poses)
        )


def check_assembly(
    assembly: Assembly, library: ModuleLibrary, task: SynthesisTask
) -> FeasibilityReport:
    """Run the kinematic, static and collision tests of ``assembly`` on ``task``."""
    collision_stage = CollisionStage()  # the branch kept must pass it too, as in synthesis
    stage = KinematicStaticStage(collision=collision_stage)
    res = stage.apply([Candidate(assembly.names)], task, library)
    cand = res.survivors[0] if res.survivors else None
    lost = res.eliminated[0] if res.eliminated else None
    branch = lost.reason if lost is not None and lost.stage == stage.name else ""
    arm = CandidateArm.for_task(assembly, task)
    margin = limit_margin(arm.lower, arm.upper, *CLIK_MARGIN)  # (n,)
    seed = twin_seed(assembly.names, library)  # the kinematic stage's seed
    ik = IKSolver(arm, task.free_tool_axis, table_size=stage.table_size, seed=seed)
    inner = IKSolver(
        arm, task.free_tool_axis, table_size=stage.table_size, seed=seed, margin=margin
    )
    data = arm.robot.model.createData()
    closed = task.grip > 0.5 if task.grip is not None else np.zeros(task.n_steps, dtype=bool)
    poses = []
    for i, step in enumerate(task.sample_indices):
        step = int(step)
        if cand is not None and cand.q_samples is not None:
            q = cand.q_samples[i]
            r = ik.solve(task.pose(step), q[arm.arm], bool(closed[step]))
        else:
            r = ik.solve_seeded(task.pose(step), stage.starts, bool(closed[step]))
            q = arm.full(r.q, bool(closed[step]))
        tau = static_torques(arm, task, q, step, data)
        ratio = float(np.max(np.abs(tau) / arm.peak_torque))
        problem = ""
        if not r.success:
            problem = (f"not reached: {r.position_error * 1e3:.2f} mm / "
                       f"{np.rad2deg(r.rotation_error):.3f} deg left")  # fmt: skip
        elif margin_depth(r.q, arm.lower, arm.upper, margin).max() > 0:  # run margin: others?
            if not inner.solve_seeded(task.pose(step), RUN_SEEDS, bool(closed[step])).success:
                problem = _margin_problem(arm, r.q, margin)
        elif ratio > 1.0:
            j = int(np.argmax(np.abs(tau) / arm.peak_torque))
            problem = (
                f"static torque of {arm.names[j]} {abs(tau[j]):.2f} N m "
                f"> peak {arm.peak_torque[j]:.2f}"
            )
        poses.append(PoseCheck(step, float(task.t[step]), r.success, r.position_error,
                               r.rotation_error, ratio, problem))  # fmt: skip
    collision = lost.reason if lost is not None and lost.stage == collision_stage.name else ""
    timing, duration, trajectory = "", None, None
    if cand is not None and not branch and not collision:
        for later in (TimeScalingStage(), DynamicReplayStage()):  # as synthesis, in order
            out = later.apply([cand], task, library)
            if out.eliminated:
                timing = f"{later.name}: {out.eliminated[0].reason}"
                break
            cand = out.survivors[0]
        else:
            duration, trajectory = float(cand.metrics["duration"]), cand.trajectory
    return FeasibilityReport(
        assembly.sequence, poses, branch, collision, timing, duration, trajectory
    )


def _margin_problem(arm: CandidateArm, q: np.ndarray, margin: np.ndarray) -> str:
    """A pose reached only with a joint inside the run's limit margin, named."""
    j = int(np.argmax(margin_depth(q, arm.lower, arm.upper, margin)))
    return (
        f"reached only with {arm.names[j]} at {q[j]:.4g}, within the run's limit margin "
        f"{margin[j]:.3g} of its range [{arm.lower[j]:.4g}, {arm.upper[j]:.4g}]"
    )
