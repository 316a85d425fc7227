"""Candidates, eliminations and the per-assembly arm model every expensive stage shares.

A :class:`Candidate` is an assembly (its module names) plus what the stages have computed for
it so far; each stage returns a new candidate (``dataclasses.replace``) or an
:class:`Elimination` with the reason. The :class:`CandidateArm` splits the joints of an assembly
into the arm variables (actuated joints of the non-tool modules) and the tool joints, which are
held fixed: a passive spring slide (the pen) at mid travel, gripper fingers open or closed.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.pinocchio_model import RobotModel, build_pinocchio
from flexauto.geometry import SE3

__all__ = ["Candidate", "CandidateArm", "Elimination", "StageOutcome", "candidate_seed"]


def candidate_seed(sequence: str) -> int:
    """A seed that depends only on the assembly string (stable across processes)."""
    return zlib.crc32(sequence.encode())


@dataclass(frozen=True)
class Elimination:
    """Why a candidate left the funnel.

    Attributes:
        sequence: The assembly string.
        stage: Name of the stage that eliminated it.
        reason: One line naming the failing pose, joint or value.
    """

    sequence: str
    stage: str
    reason: str


@dataclass(frozen=True, eq=False)
class Candidate:
    """An assembly and the results of the stages it passed.

    Attributes:
        names: Module names, base first.
        q_samples: Joint positions at the task's sampled poses (full model order).  # (S, nq)
        q_path: Joint positions at the task's waypoints (full model order).  # (W, nq)
        trajectory: The time-scaled joint trajectory (``t, q, qd, qdd, tau``), once scaled.
        metrics: Scalars for the report and the ranking (duration [s], energy [J] ...).
    """

    names: tuple[str, ...]
    q_samples: np.ndarray | None = None
    q_path: np.ndarray | None = None
    trajectory: dict[str, np.ndarray] | None = None
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def sequence(self) -> str:
        """The assembly string."""
        return ",".join(self.names)

    def __repr__(self) -> str:
        done = [k for k in ("q_samples", "q_path", "trajectory") if getattr(self, k) is not None]
        return f"Candidate({self.sequence!r}, computed={done})"


@dataclass(frozen=True)
class StageOutcome:
    """What one stage did to a batch of candidates.

    Attributes:
        survivors: Candidates that passed, in input order.
        eliminated: One entry per candidate that failed.
    """

    survivors: list[Candidate]
    eliminated: list[Elimination]

    @classmethod
    def partition(
        cls, candidates: Iterable[Candidate], judge: Callable[[Candidate], Candidate | Elimination]
    ) -> StageOutcome:
        """Split ``candidates`` by ``judge``: an updated candidate survives, an elimination
        does not; input order is kept."""
        survivors: list[Candidate] = []
        eliminated: list[Elimination] = []
        for cand in candidates:
            res = judge(cand)
            if isinstance(res, Elimination):
                eliminated.append(res)
            else:
                survivors.append(res)
        return cls(survivors, eliminated)

    @classmethod
    def by_reason(
        cls, candidates: Iterable[Candidate], stage: str, reason: Callable[[Candidate], str]
    ) -> StageOutcome:
        """Split ``candidates`` by ``reason``: empty keeps the candidate, else it is
        eliminated by ``stage`` with that reason."""

        def judge(cand: Candidate) -> Candidate | Elimination:
            why = reason(cand)
            return Elimination(cand.sequence, stage, why) if why else cand

        return cls.partition(candidates, judge)


@dataclass(frozen=True, eq=False)
class CandidateArm:
    """The pinocchio model of an assembly with its arm variables singled out.

    Attributes:
        assembly: The assembly.
        robot: Its pinocchio model (placed at the task's base pose).
        arm: Indices of the arm variables in ``q``.  # (n,)
        q_open: Full ``q`` with the tool joints at their fixed open value.  # (nq,)
        q_closed: Same with gripper fingers closed.  # (nq,)
        lower: Arm position limits [rad].  # (n,)
        upper: Arm position limits [rad].  # (n,)
        peak_torque: Arm peak torques [N m].  # (n,)
        velocity: Arm velocity limits [rad/s].  # (n,)
        acceleration: Arm acceleration limits [rad/s^2].  # (n,)
        names: Arm joint names (``m<k>_<joint>``).
    """

    assembly: Assembly
    robot: RobotModel
    arm: np.ndarray
    q_open: np.ndarray
    q_closed: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    peak_torque: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    names: tuple[str, ...]

    @classmethod
    def build(cls, assembly: Assembly, base_pose: SE3 | None = None) -> CandidateArm:
        """Split the joints of ``assembly`` and build its pinocchio model."""
        robot = build_pinocchio(assembly, base_pose)
        arm, q_open, q_closed = [], [], []
        for i, info in enumerate(assembly.joints):
            j = info.joint
            tool = assembly.modules[info.module_index].kind == "eef"
            if not j.passive and not tool:
                arm.append(i)
                q_open.append(0.0)
                q_closed.append(0.0)
            elif j.passive:
                mid = 0.5 * (j.lower + j.upper)  # the pen: mid travel, about 20 N of spring
                q_open.append(mid)
                q_closed.append(mid)
            else:  # gripper finger: open at the lower, closed at the upper limit
                q_open.append(j.lower)
                q_closed.append(j.upper)
        joints = [assembly.joints[i] for i in arm]
        return cls(
            assembly, robot, np.array(arm, dtype=int), np.array(q_open), np.array(q_closed),
            np.array([x.joint.lower for x in joints]), np.array([x.joint.upper for x in joints]),
            np.array([x.joint.peak_torque for x in joints]),
            np.array([x.joint.velocity for x in joints]),
            np.array([x.joint.acceleration for x in joints]),
            tuple(x.name for x in joints),
        )  # fmt: skip

    @property
    def n(self) -> int:
        """Number of arm variables."""
        return int(self.arm.size)

    @property
    def nq(self) -> int:
        """Number of model joints (arm and tool)."""
        return int(self.robot.model.nq)

    def full(self, q_arm: npt.ArrayLike, closed: bool = False) -> np.ndarray:
        """Full ``q`` from arm values, tool joints at their fixed value.  # (nq,)"""
        q = (self.q_closed if closed else self.q_open).copy()
        q[self.arm] = np.asarray(q_arm, dtype=float)
        return q

    def full_path(self, q_arm: npt.ArrayLike, closed: npt.ArrayLike | None = None) -> np.ndarray:
        """Full ``q`` for a path of arm values ``(N, n)``; ``closed`` per step.  # (N, nq)"""
        qa = np.asarray(q_arm, dtype=float)
        c = np.zeros(len(qa), dtype=bool) if closed is None else np.asarray(closed, dtype=bool)
        out = np.where(c[:, None], self.q_closed[None, :], self.q_open[None, :])
        out[:, self.arm] = qa
        return out

    def __repr__(self) -> str:
        return f"CandidateArm({self.assembly.sequence!r}, arm={list(self.names)})"
