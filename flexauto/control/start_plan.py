"""What the start-up planner (:mod:`flexauto.control.planner`) decides: how each IK branch
does along the task (:class:`BranchRating`: limits, torques, collisions, singularities, speed,
the collision-free start-up route) and the branch chosen among them (:class:`StartPlan`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexauto.assembly.arm import TORQUE_FRACTION

__all__ = ["BranchRating", "StartPlan"]


@dataclass(frozen=True)
class BranchRating:
    """How one IK branch does along the task.

    Attributes:
        seed: The seed the start-up IK starts from [rad].  # (n,)
        q_start: The converged first pose [rad].  # (n,)
        torque_ratio: Largest ``|τ| / τ_peak`` over the dry run and start-up motion.
        limited: Whether the dry run hit a position or velocity limit.
        collides: Whether the collision check vetoed it.
        sigma_min: Smallest singular value met.
        distance: Joint-space distance from the rest pose [rad].
        speed_ratio: Largest ``|q̇_d| / q̇_max`` the unclipped dry run needed.
        speed_joint: Arm joint (index into the arm joints) where it was needed.
        via: Waypoints of the collision-free start-up move between rest and ``q_start``
            (:func:`~flexauto.control.startup.collision_free_via`; empty: the direct move).
            # each (n,)
        ranked_torque_ratio: On the ranked branch whose dry run keeps to the ranked joint path
            (:data:`RANKED_DRIFT`), the largest ``|τ| / τ_peak`` of that path and the start-up
            motion: the torque it is judged by (``torque_ratio`` stays the dry run's); None
            on the other branches.
    """

    seed: np.ndarray
    q_start: np.ndarray
    torque_ratio: float
    limited: bool
    collides: bool
    sigma_min: float
    distance: float
    speed_ratio: float = 0.0
    speed_joint: int = 0
    via: tuple[np.ndarray, ...] = ()
    ranked_torque_ratio: float | None = None

    @property
    def judged_torque_ratio(self) -> float:
        """``ranked_torque_ratio`` where there is one, else the dry run's ``torque_ratio``."""
        ranked = self.ranked_torque_ratio
        return self.torque_ratio if ranked is None else ranked

    @property
    def feasible(self) -> bool:
        """Within position limits, the enforced torques (``TORQUE_FRACTION`` of the peaks,
        :attr:`judged_torque_ratio`) and collision-free (speed is fixed by re-timing)."""
        return (
            not self.limited and not self.collides
            and self.judged_torque_ratio <= TORQUE_FRACTION
        )  # fmt: skip

    def score(self, sigma0: float = 0.02) -> tuple[int, int, int, float, float, float]:
        """Sort key: feasible first; among infeasible branches those that stay inside the
        position limits and collision-free (a torque excess is recoverable by re-timing, a
        clipped joint loses the task); then clear of singularities (``σ_min ≥ sigma0``: the
        pseudo-inverse never damps), then the dry run's torque ratio (every branch has one),
        speed ratio and distance."""
        return (
            0 if self.feasible else 1,
            int(self.limited) + int(self.collides),
            0 if self.sigma_min >= sigma0 else 1,
            round(self.torque_ratio, 1),  # the dry run's: like for like on every branch
            round(self.speed_ratio, 1),
            self.distance,
        )


@dataclass(frozen=True)
class StartPlan:
    """The chosen start-up branch and every branch rated.

    Attributes:
        seed: Seed for the controller's start-up IK.  # (n,)
        chosen: Rating of the chosen branch.
        ratings: The branches rated (all distinct branches, or only those near the
            preferred start when one of them was feasible).
        branches: Distinct branches the start-up IK found (0: ``len(ratings)``).
    """

    seed: np.ndarray
    chosen: BranchRating
    ratings: tuple[BranchRating, ...]
    branches: int = 0

    def __post_init__(self) -> None:
        if not self.branches:
            object.__setattr__(self, "branches", len(self.ratings))

    def __repr__(self) -> str:
        c = self.chosen
        return (
            f"StartPlan(branches={len(self.ratings)}, torque_ratio={c.torque_ratio:.2f}, "
            f"feasible={c.feasible}, q_start={np.round(c.q_start, 3)})"
        )
