"""Synthesis' use of the one IK core (:mod:`flexauto.assembly.ik`).

One :class:`IKSolver` per candidate assembly: a :class:`~flexauto.assembly.ik.PoseIK` on the
candidate's arm (tool joints as the task holds them: a spring tool compressed by the task's
press force, fingers open or closed) and a :class:`~flexauto.assembly.ik.SeedTable` seeded by
the assembly string, so a solve starts from the nearest forward-kinematics samples of its
target; along a path each solve is warm-started from the previous solution.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from flexauto.assembly.ik import POSITION_TOL, ROTATION_TOL, IKResult, PoseIK, SeedTable
from flexauto.assembly.ik import fk_batch as _fk_batch
from flexauto.geometry import SE3
from flexauto.synthesis.candidate import CandidateArm, candidate_seed

__all__ = ["POSITION_TOL", "ROTATION_TOL", "IKResult", "IKSolver", "fk_batch"]


def fk_batch(arm: CandidateArm, q: npt.ArrayLike) -> np.ndarray:
    """Tcp poses for many full joint vectors of ``arm``.  # (N, 4, 4)

    Args:
        arm: The candidate's arm.
        q: Joint positions, model order.  # (N, nq)
    """
    return _fk_batch(arm.robot.model, arm.robot.tcp_frame, q)


class IKSolver:
    """Seeded multi-start IK for one candidate assembly.

    Args:
        arm: The candidate's arm (placed at the task's base pose).
        free_axis: Leave rotation about the tcp z axis free.
        table_size: Forward-kinematics samples in the seed table.
        max_iter: LM iterations per start.
        seed: Seed of the table (default: from the assembly string).
        margin: Kept from each position limit [rad] or [m], one or one per joint (the
            table is drawn inside too).  # (n,)
    """

    def __init__(
        self,
        arm: CandidateArm,
        free_axis: bool = False,
        table_size: int = 4096,
        max_iter: int = 40,
        seed: int | None = None,
        margin: float | npt.ArrayLike = 0.0,
    ) -> None:
        self.arm = arm
        self.free_axis = free_axis
        self.core = PoseIK(arm.model, free_axis, max_iter, margin, q_tool=arm.q_open)
        table_seed = candidate_seed(arm.assembly.sequence) if seed is None else seed
        self.table = SeedTable(self.core, table_size, table_seed)

    @property
    def max_iter(self) -> int:
        """LM iterations per start."""
        return self.core.max_iter

    def _tool(self, closed: bool) -> np.ndarray:
        return self.arm.q_closed if closed else self.arm.q_open

    def seeds(self, target: SE3, k: int) -> np.ndarray:
        """Arm joint positions of the ``k`` table samples nearest to ``target``, as drawn (not
        turned onto it as :meth:`solve_seeded`'s: the kinematic stage follows its branches from
        these, and from turned ones it ranked other assemblies first on the shipped scenes,
        door best 4.605 s on another arm, pick-and-place 5.82 -> 5.93 s).  # (k, n)"""
        return self.table.nearest(target, k)

    def solve(
        self,
        target: SE3,
        q0: npt.ArrayLike,
        closed: bool = False,
        max_iter: int | None = None,
        precision: float = 1.0,
    ) -> IKResult:
        """Solve for ``target`` from the arm start ``q0`` [rad].

        Args:
            target: Desired tcp pose in the world.
            q0: Start [rad].  # (n,)
            closed: Gripper fingers closed (they do not move the tcp; kept for completeness).
            max_iter: Iteration limit (default: the solver's).
            precision: Factor on both tolerances (below 1 for a smooth joint path).
        """
        res = self.core.solve(
            target,
            q0,
            self._tool(closed),
            max_iter,
            POSITION_TOL * precision,
            ROTATION_TOL * precision,
        )
        if precision == 1.0 or res.success:
            return res
        ok = res.position_error <= POSITION_TOL and res.rotation_error <= ROTATION_TOL
        return res._replace(success=ok)

    def solve_seeded(self, target: SE3, starts: int = 8, closed: bool = False) -> IKResult:
        """Solve from the nearest table samples turned onto the target about the first and
        last arm joints (:meth:`~flexauto.assembly.ik.SeedTable.nearest_turned`), one after
        the other, until one succeeds.

        Returns:
            The first successful result, else the one with the smallest position error.
        """
        tool = self._tool(closed)
        first = self.core.solve(target, self.table.nearest_turned(target, 1)[0], tool)
        if first.success or starts <= 1:
            return first
        rest = self.core.solve_from(target, self.table.nearest_turned(target, starts)[1:], tool)
        return rest if rest.success or rest.position_error < first.position_error else first

    def tcp(self, q_arm: npt.ArrayLike, closed: bool = False) -> SE3:
        """Tcp pose for arm positions ``q_arm``."""
        return self.core.tcp(q_arm, self._tool(closed))

    def __repr__(self) -> str:
        return (
            f"IKSolver({self.arm.assembly.sequence!r}, free_axis={self.free_axis}, "
            f"table={len(self.table)})"
        )
