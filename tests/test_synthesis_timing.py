"""Dry friction at rest in the time-scaling torques: rounding residue is rest, not motion."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from flexauto.assembly.assembly import Assembly
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import CandidateArm
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import REST_SPEED, joint_torques, moving_sign


@given(st.floats(-10.0, 10.0, allow_nan=False))
def test_moving_sign_is_zero_at_rest_and_the_sign_in_motion(v: float) -> None:
    s = float(moving_sign(np.array([v]))[0])
    assert s == (0.0 if abs(v) <= REST_SPEED else np.sign(v))


def test_rest_sample_torque_does_not_flip_on_rounding() -> None:
    task = SynthesisTask.from_scene("door")
    s = ModuleSet.load("lwa4p_paper", ee="pen")
    names = ("base", "pb145", "link350", "pb115", "link350", "pb145", "pen")
    arm = CandidateArm.for_task(Assembly.from_names(names, s.library), task)
    nq = arm.robot.model.nq
    assert np.any(arm.robot.coulomb[:nq] > 0)  # a friction term that could flip
    q = np.tile(np.linspace(-0.5, 0.5, nq), (4, 1))
    qd = np.zeros((4, nq))
    qd[1], qd[2], qd[3] = 1e-31, -1e-31, -0.0
    steps = np.full(4, task.n_steps - 1)
    tau = joint_torques(arm, task, q, qd, np.zeros((4, nq)), steps)
    for k in (1, 2, 3):  # equal up to the residue's own B q' (1e-30), not tau_c apart
        np.testing.assert_allclose(tau[k], tau[0], rtol=0, atol=1e-12)
    moving = qd.copy()
    moving[0] = 1e-3  # in motion the friction is there: tau differs by tau_c
    tau_m = joint_torques(arm, task, q, moving, np.zeros((4, nq)), steps)
    np.testing.assert_allclose(
        tau_m[0] - tau[0], arm.robot.coulomb + arm.robot.viscous * 1e-3, rtol=0, atol=1e-4
    )  # fmt: skip  (Coriolis at 1e-3 rad/s: 1e-6)
