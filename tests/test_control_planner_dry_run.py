"""The planner's kinematic dry run (eq. (1)'s rows stacked once, limits tested on floats)
equals the loop it replaced (``Clik.step`` on ``reference.sample(k)``, numpy tests) exactly,
on every branch of the door's first pose, with the torque ratio and the collision veto."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import SceneSetup, build_world, plan_contact
from flexauto.backends.collision import CollisionCheck
from flexauto.control import Clik, ClikState, ControlModel, Gains, TaskReference
from flexauto.control.branch_torque import torque_ratio as _torque_ratio
from flexauto.control.planner import _dry_run, _DryRun, _start_branches
from flexauto.control.reference import load_traj

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


def plain_dry_run(arm, clik, reference, q_start, torque, collides, dry_dt, ratio) -> _DryRun:  # type: ignore[no-untyped-def]
    """The dry run as it was written before (one ``Clik.step`` per sample, numpy tests)."""
    stride = max(1, min(round(dry_dt / reference.dt), len(reference) // 20))
    dt = stride * reference.dt
    limited, hit, smin, speed, speed_joint = False, False, np.inf, 0.0, 0
    (lo, hi), vmax = clik.limits, arm.velocity[arm.arm]
    state = ClikState.at_rest(q_start)
    for k in range(0, len(reference), stride):
        state = clik.step(state, dt, *reference.sample(k), guard=False)
        limited = limited or bool(np.any(state.q < lo) or np.any(state.q > hi))
        need = np.abs(state.qd) / vmax
        if need.max() > speed:
            speed, speed_joint = float(need.max()), int(np.argmax(need))
        smin = min(smin, state.sigma_min)
        if (k // stride) % 5 == 0:
            ratio = max(ratio, torque(state.q, state.qd, state.qdd, k))
            if collides is not None and not hit and collides(arm.full_q(state.q)):
                hit = True
    return _DryRun(ratio, limited, hit, smin, speed, speed_joint)


@pytest.fixture(scope="module")
def door():  # type: ignore[no-untyped-def]
    assembly = Assembly.from_string(SEQ)
    scene = SceneSetup.load("door")
    world = build_world(assembly, scene)
    data = load_traj(FIX / "door_traj.npz")
    contact = plan_contact(world, data["position"], data["quaternion"], 0.01)
    ref = TaskReference.from_arrays(
        data["t"] * 1.5, contact.position, data["quaternion"], 0.002, {"contact": contact.weight}
    )
    arm = ControlModel.from_assembly(assembly, scene.base_pose)
    clik = Clik(arm, Gains())
    starts = _start_branches(arm, clik, ref, np.zeros(arm.n), 24, (), None)
    return arm, clik, ref, starts, scene.wrench, CollisionCheck(world, assembly)


@pytest.mark.parametrize("dry_dt", [0.01, 0.002, 0.006])
def test_dry_run_equals_the_sample_by_sample_loop(door, dry_dt: float) -> None:  # type: ignore[no-untyped-def]
    arm, clik, ref, starts, wrench, collides = door
    torque = _torque_ratio(arm, ref, wrench)
    seen_limited = False
    for _, q in starts[:4] if dry_dt < 0.01 else starts:
        new = _dry_run(arm, clik, ref, q, torque, collides, dry_dt, 0.25)
        old = plain_dry_run(arm, clik, ref, q, torque, collides, dry_dt, 0.25)
        assert new == old
        seen_limited = seen_limited or new.limited
    if dry_dt == 0.01:
        assert len(starts) > 3 and seen_limited  # branches that leave the limits, too


def test_dry_run_limit_test_matches_numpy_past_the_limits(door) -> None:  # type: ignore[no-untyped-def]
    """A start outside the position limits is limited from the first step, as numpy says."""
    arm, clik, ref, starts, wrench, _ = door
    lo, hi = clik.limits
    q = np.clip(starts[0][1], lo, hi)
    q[2] = hi[2] + 0.05
    torque = _torque_ratio(arm, ref, wrench)
    new = _dry_run(arm, clik, ref, q, torque, None, 0.01, 0.0)
    assert new == plain_dry_run(arm, clik, ref, q, torque, None, 0.01, 0.0)
    assert new.limited
