"""Choosing the start-up IK branch before the robot moves (no user step).

The CLIK of eq. (1) converges to whichever IK branch its start lies in. From a handful of
deterministic seeds (the rest pose first), the planner solves the first pose, then dry-runs
the CLIK kinematically along the whole reference (at a coarser period) and rates each
branch: it must stay inside the position limits, keep ``σ_min`` above zero, and need no more
than the peak torques (inverse dynamics along the dry run and the start-up motion, gravity,
friction and the expected contact wrench). An optional collision callback vetoes branches
whose task path collides, or whose start-up move collides however it is routed
(:func:`~flexauto.control.startup.collision_free_via`; the rating keeps the route). The
branch with the smallest peak torque ratio wins; ties go to the one nearer the rest pose.

The branch synthesis ranked (``preferred``, with the ranked time law) is judged by the
torques of the joint path synthesis verified (the law's ``q, q̇, q̈`` through the same
inverse dynamics, friction and contact-weighted wrench) as long as its dry run keeps to that
path (within :data:`RANKED_DRIFT`): the dry run steps the CLIK at ``dry_dt``, so a short
acceleration spike of the reference is held 5 times its length and its torque overstated.
On the IMPROV door best (8 arm joints) the dry run said 1.18 of the peaks where the ranked
path needs 0.87 (the spike: where the pressing reference reaches its depth and leaves it,
:meth:`~flexauto.backends.contact.ContactPlan.pressed`, 5-8 m/s² for ~10 ms; the CLIK at the
2 ms period asks 1.06 there on every branch), and the run started on another branch.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from flexauto.control.branch_torque import RankedPath, torque_ratio
from flexauto.control.clik import Clik
from flexauto.control.dry_run import DRY_STEPS, CollisionCheck, DryRun, dry_run
from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference
from flexauto.control.start_plan import BranchRating, StartPlan
from flexauto.control.startup import StartupMove, collision_free_via
from flexauto.control.time_law import TimeLaw
from flexauto.errors import ControlError

__all__ = ["DRY_STEPS", "RANKED_DRIFT", "BranchRating", "StartPlan", "plan_start"]

RANKED_DRIFT = 0.05
"""[rad]: largest joint distance between the dry run from the ranked start and the ranked
joint path at which the branch is still judged by that path's torques (the IMPROV door best's
8-joint arm: 0.021 rad, its null space damped by eq. (1))."""

_DryRun, _dry_run = DryRun, dry_run  # the dry run's old names here (its tests import them)


def _seeds(arm: ControlModel, q_rest: np.ndarray, count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    lo, hi = arm.lower[arm.arm], arm.upper[arm.arm]
    seeds = [q_rest.copy()]
    for _ in range(count - 1):
        seeds.append(rng.uniform(0.6 * lo, 0.6 * hi))
    return seeds


def plan_start(
    arm: ControlModel,
    reference: TaskReference,
    q_rest: npt.ArrayLike,
    gains: Gains | None = None,
    wrench_tcp: npt.ArrayLike | None = None,
    collides: CollisionCheck | None = None,
    n_seeds: int = 24,
    dry_dt: float = 0.01,
    extra_seeds: Sequence[npt.ArrayLike] = (),
    preferred: npt.ArrayLike | None = None,
    ranked: TimeLaw | None = None,
) -> StartPlan:
    """Rate the IK branches of the first pose and pick the best (see the module doc).

    Args:
        arm: The controller's model.
        reference: The task reference.
        q_rest: Arm rest configuration [rad].  # (n,)
        gains: Controller gains.
        wrench_tcp: Expected tool wrench, tcp axes, weighted by the ``contact`` signal.
        collides: Optional veto on arm configurations.
        n_seeds: Seeds tried (the rest pose is the first).
        dry_dt: Period of the kinematic dry run [s].
        extra_seeds: Arm configurations tried first, e.g. the start of a joint path that
            synthesis verified along the whole task.  # each (n,)
        preferred: The start configuration synthesis ranked the task with [rad]: its branch
            is chosen whenever it is feasible (what synthesis ranks is what runs); the
            others only when it is not.  # (n,)
        ranked: The time law ``reference`` is timed by, with the ranked joint path and its
            ``q̇, q̈`` (:meth:`TimeLaw.from_joint_trajectory`): the preferred branch's torques
            are judged on that path (see the module doc). None: on the dry run.

    Raises:
        ControlError: No seed converged at the first pose.
    """
    gains = gains or Gains()
    clik = Clik(arm, gains)
    q_rest = np.asarray(q_rest, dtype=float)
    starts = _start_branches(arm, clik, reference, q_rest, n_seeds, extra_seeds, preferred)

    path = None if preferred is None else RankedPath.of(arm, reference, ranked)

    def rate(i: int, along: RankedPath | None = None) -> BranchRating:
        seed, q = starts[i]
        return _rate(arm, clik, reference, q_rest, seed, q, gains, wrench_tcp, collides, dry_dt,
                     along)  # fmt: skip

    rated: dict[int, BranchRating] = {}
    if preferred is not None:
        # The preferred branch wins whenever it is feasible, whatever the others rate: rate
        # the branches near it first (in order) and stop at the first feasible one.
        chosen = _first_feasible_near(
            starts, np.asarray(preferred, dtype=float), lambda i: rate(i, path), rated
        )
        if chosen is not None:
            return StartPlan(chosen.seed, chosen, tuple(rated.values()), len(starts))
    ratings = [rated[i] if i in rated else rate(i) for i in range(len(starts))]
    best = min(ratings, key=lambda r: r.score(gains.dls_sigma))
    return StartPlan(best.seed, best, tuple(ratings), len(starts))


def _start_branches(
    arm: ControlModel,
    clik: Clik,
    reference: TaskReference,
    q_rest: np.ndarray,
    n_seeds: int,
    extra_seeds: Sequence[npt.ArrayLike],
    preferred: npt.ArrayLike | None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The distinct IK solutions of the first pose, as ``(seed, q)`` pairs (n,) each [rad],
    from ``preferred``, ``extra_seeds`` and ``n_seeds`` deterministic seeds, in that order.

    Raises:
        ControlError: No seed converged.
    """
    s0 = reference.sample(0)
    starts: list[tuple[np.ndarray, np.ndarray]] = []
    seeds = [np.asarray(s, dtype=float) for s in extra_seeds]
    if preferred is not None:
        seeds.insert(0, np.asarray(preferred, dtype=float))
    for seed in [*seeds, *_seeds(arm, q_rest, n_seeds)]:
        q, err = clik.pose_ik(seed, s0.p, s0.quat)
        if err > 1e-5:
            continue
        if any(np.abs(q - other).max() < 1e-2 for _, other in starts):
            continue
        starts.append((q, q))
    if not starts:
        raise ControlError(
            f"the start-up IK found no solution for the first pose {np.round(s0.p, 4)} m "
            f"of the task with assembly {arm.robot.assembly.sequence!r}"
        )
    return starts


def _first_feasible_near(
    starts: list[tuple[np.ndarray, np.ndarray]],
    preferred: np.ndarray,
    rate: Callable[[int], BranchRating],
    rated: dict[int, BranchRating],
) -> BranchRating | None:
    """Rate the branches within 0.01 rad of ``preferred`` (n,) in order, into ``rated`` by
    index; the first feasible one (None: none is)."""
    for i, (_, q) in enumerate(starts):
        if np.abs(q - preferred).max() < 1e-2:
            rated[i] = rate(i)
            if rated[i].feasible:
                return rated[i]
    return None


def _rate(
    arm: ControlModel,
    clik: Clik,
    reference: TaskReference,
    q_rest: np.ndarray,
    seed: np.ndarray,
    q_start: np.ndarray,
    gains: Gains,
    wrench_tcp: npt.ArrayLike | None,
    collides: CollisionCheck | None,
    dry_dt: float,
    ranked: RankedPath | None = None,
) -> BranchRating:
    """The branch that starts at ``q_start`` rated: its start-up move from ``q_rest``
    (routed around what ``collides`` flags) and a kinematic dry run along ``reference``;
    with ``ranked`` (the preferred branch), also the ranked path's torques, which judge it
    when the dry run keeps within :data:`RANKED_DRIFT` of that path."""
    torque = torque_ratio(arm, reference, wrench_tcp)
    idx = arm.arm
    hit = False
    via: tuple[np.ndarray, ...] = ()
    if collides is not None:  # the start-up move: direct, or around what the rules flag
        veto = collides
        found, _ = collision_free_via(arm, q_rest, q_start, lambda q: "hit" if veto(q) else "")
        hit, via = found is None, found or ()
    move = StartupMove.within_limits(
        [q_rest, *via, q_start], arm.velocity[idx], arm.acceleration[idx], gains.p2p_speed_scale
    )
    ratio = 0.0
    for p2p in move.segments:
        for t in np.linspace(0.0, p2p.duration, 25):
            q, qd, qdd = p2p(float(t))
            ratio = max(ratio, torque(q, qd, qdd, -1))
    track = None if ranked is None else ranked.track
    dry = dry_run(arm, clik, reference, q_start, torque, None if hit else collides, dry_dt,
                   ratio, track)  # fmt: skip
    judged = None
    if ranked is not None and dry.drift <= RANKED_DRIFT:
        judged = ranked.torque_ratio(torque, ratio)
    distance = float(np.linalg.norm(q_start - q_rest))
    return BranchRating(seed, q_start, dry.ratio, dry.limited, hit or dry.hit, dry.sigma_min,
                        distance, dry.speed, dry.speed_joint, via, judged)  # fmt: skip
