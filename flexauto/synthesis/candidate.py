"""Candidates, eliminations and the per-assembly arm model every expensive stage shares.

A :class:`Candidate` is an assembly (its module names) plus what the stages have computed for
it so far; each stage returns a new candidate (``dataclasses.replace``) or an
:class:`Elimination` with the reason. The :class:`CandidateArm` is synthesis' view of the one arm
model (:mod:`flexauto.assembly.arm`): arm variables, and the tool joints held as the task holds
them (a pressing spring tool compressed by the task's force, fingers open or closed).
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.assembly.pinocchio_model import RobotModel
from flexauto.geometry import SE3

__all__ = [
    "Candidate", "CandidateArm", "Elimination", "StageOutcome", "candidate_seed",
    "task_press_force",
]  # fmt: skip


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
    """Synthesis' view of the one arm model: arm-only limits, the tool as the task holds it.

    A thin view of :class:`~flexauto.assembly.arm.ArmModel` (nothing is decided here): the
    tool joints sit at the arm model's values, a spring tool compressed by the task's press
    force (the pen at 20 N: mid travel), fingers open or closed.

    Attributes:
        model: The arm model.
        press: The task's pressing force along the tool axis [N] (0: none).
        q_open: Full ``q`` with the tool open (pressing when the task presses).  # (nq,)
        q_closed: Same with gripper fingers closed.  # (nq,)
    """

    model: ArmModel
    press: float
    q_open: np.ndarray
    q_closed: np.ndarray

    @classmethod
    def build(
        cls, assembly: Assembly, base_pose: SE3 | None = None, press: float = 0.0
    ) -> CandidateArm:
        """The view of ``assembly``'s arm model; ``press`` [N] compresses a spring tool."""
        model = ArmModel.from_assembly(assembly, base_pose)
        return cls(model, press, model.tool_q(False, press), model.tool_q(True, press))

    @classmethod
    def for_task(cls, assembly: Assembly, task: Any) -> CandidateArm:
        """The view for a :class:`~flexauto.synthesis.task.SynthesisTask`: its base pose and
        the tool-axis force of its wrench (a spring tool presses with it)."""
        return cls.build(assembly, task.base_pose, task_press_force(task))

    @property
    def assembly(self) -> Assembly:
        """The assembly."""
        return self.model.assembly

    @property
    def robot(self) -> RobotModel:
        """Its pinocchio model (at the task's base pose)."""
        return self.model.robot

    @property
    def arm(self) -> np.ndarray:
        """Indices of the arm variables in ``q``.  # (n,)"""
        return self.model.arm

    @property
    def names(self) -> tuple[str, ...]:
        """Arm joint names (``m<k>_<joint>``)."""
        return self.model.names

    @property
    def lower(self) -> np.ndarray:
        """Arm position limits [rad].  # (n,)"""
        return self.model.arm_lower

    @property
    def upper(self) -> np.ndarray:
        """Arm position limits [rad].  # (n,)"""
        return self.model.arm_upper

    @property
    def peak_torque(self) -> np.ndarray:
        """Arm peak torques [N m].  # (n,)"""
        return self.model.arm_peak_torque

    @property
    def velocity(self) -> np.ndarray:
        """Arm velocity limits [rad/s].  # (n,)"""
        return self.model.arm_velocity

    @property
    def acceleration(self) -> np.ndarray:
        """Arm acceleration limits [rad/s^2].  # (n,)"""
        return self.model.arm_acceleration

    @property
    def n(self) -> int:
        """Number of arm variables."""
        return self.model.n

    @property
    def nq(self) -> int:
        """Number of model joints (arm and tool)."""
        return self.model.nq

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
        seq, names = self.assembly.sequence, list(self.names)
        return f"CandidateArm({seq!r}, arm={names}, press={self.press:g} N)"


def task_press_force(task: Any) -> float:
    """The force a spring tool presses with on ``task``: the tool-axis force of its wrench
    where it is active (0 when it pulls or never acts) [N]."""
    active = np.asarray(getattr(task, "wrench_active", [True]), dtype=bool)
    force = float(np.asarray(task.wrench, dtype=float)[2])
    return force if force > 0 and active.any() else 0.0
