"""The kinematic dry run of one start-up branch: the CLIK of eq. (1) stepped along the whole
reference from the branch's first pose at a coarser period (unguarded), recording whether it
leaves the position limits, the largest torque ratio and joint speed it needs, the smallest
singular value it meets, whether the task path collides, and how far it strays from a given
joint path (the ranked one)."""

from __future__ import annotations

from collections.abc import Callable
from operator import gt as _gt
from operator import lt as _lt
from typing import NamedTuple

import numpy as np

from flexauto.control.branch_torque import Torque
from flexauto.control.clik import Clik, ClikState
from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference

__all__ = ["DRY_STEPS", "CollisionCheck", "DryRun", "dry_run"]

DRY_STEPS = 20
"""Fewest dry-run steps across a task: the CLIK stepped 3 times at 10 ms over a 34 ms task
(timor's geometric-primitive arm, unlimited acceleration) rated a joint at 1.88x its velocity
limit and the run was re-timed x2.21; stepped at the 2 ms period the dry run says 0.77x and the
run's reference peaks at 0.34x (it tracks the ranked 34 ms law, 1.4 mm RMS)."""

CollisionCheck = Callable[[np.ndarray], bool]  # full-model q (nv,) -> collides?


class DryRun(NamedTuple):
    """What the kinematic dry run of one branch needed."""

    ratio: float  # peak torque ratio, the start-up move's included
    limited: bool  # left the CLIK's position limits
    hit: bool  # collided on the task path
    sigma_min: float  # smallest singular value met
    speed: float  # largest |q̇_d| / q̇_max
    speed_joint: int  # arm joint where it was needed
    drift: float = 0.0  # largest joint distance from ``track`` [rad] (0: none given)


def dry_run(
    arm: ControlModel,
    clik: Clik,
    reference: TaskReference,
    q_start: np.ndarray,
    torque: Torque,
    collides: CollisionCheck | None,
    dry_dt: float,
    ratio: float,
    track: np.ndarray | None = None,
) -> DryRun:
    """The CLIK run kinematically along ``reference`` from ``q_start`` every ``dry_dt`` [s]
    (unguarded; shorter on a task of fewer than :data:`DRY_STEPS` such steps, down to the
    reference's own period); the torque ratio (from ``ratio`` on) and ``collides`` checked
    every 5th step; with ``track`` (a joint path at every reference sample, (T, n) [rad]) how
    far it strays from it."""
    stride = max(1, min(round(dry_dt / reference.dt), len(reference) // DRY_STEPS))
    dt = stride * reference.dt
    limited, hit, smin, speed, speed_joint, drift = False, False, np.inf, 0.0, 0, 0.0
    # The guarded run clips at the limits minus the CLIK's margin: a branch that needs that
    # margin loses tracking there, so it counts as limited.
    (lo, hi), vmax = clik.limits, arm.velocity[arm.arm]
    lo_f, hi_f = lo.tolist(), hi.tolist()
    state = ClikState.at_rest(q_start)
    # the reference of every dry-run step as eq. (1)'s rows (what Clik.step stacks from
    # reference.sample(k): [p; p̈, ω̇; ṗ, ω; quat]), stacked once
    ref = reference
    rows = np.hstack([ref.p, ref.a, ref.wd, ref.v, ref.w, ref.quat])[::stride].tolist()
    for i, row in enumerate(rows):
        k = i * stride
        state = clik.step_row(state.q, state.qd, dt, row, guard=False)
        if not limited:
            q_f = state.q.tolist()
            limited = any(map(_lt, q_f, lo_f)) or any(map(_gt, q_f, hi_f))
        need = np.abs(state.qd) / vmax
        worst = need.max()
        if worst > speed:
            speed, speed_joint = float(worst), int(np.argmax(need))
        smin = min(smin, state.sigma_min)
        if track is not None:
            drift = max(drift, float(np.abs(state.q - track[k]).max()))
        if (k // stride) % 5 == 0:
            ratio = max(ratio, torque(state.q, state.qd, state.qdd, k))
            if collides is not None and not hit and collides(arm.full_q(state.q)):
                hit = True
    return DryRun(ratio, limited, hit, smin, speed, speed_joint, drift)
