"""The time-scaling stage's per-path table of toppra's custom term equals the term computed
directly at every grid point, with and without the viscous re-solve's ``ṡ``."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from flexauto.assembly.assembly import Assembly
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, CandidateArm
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import _Problem, moving_sign


def _door_problem() -> _Problem:
    """A fresh time-scaling problem (nothing remembered yet) of the door's ranked arm."""
    task = SynthesisTask.from_scene("door")
    s = ModuleSet.load("lwa4p_paper", ee="pen")
    names = ("base", "pb145", "link350", "pb115", "link350", "pb145", "pen")
    cand = KinematicStaticStage()._one(Candidate(names), task, s.library)
    assert isinstance(cand, Candidate) and cand.q_path is not None
    arm = CandidateArm.for_task(Assembly.from_names(names, s.library), task)
    return _Problem(arm, task, cand.q_path, 0.0)


def _custom_uncached(prob: _Problem, path: Any, s: float) -> np.ndarray:
    """``prob.custom`` computed directly: dry friction and the task wrench through the tcp
    Jacobian at ``path(s)``, plus viscous friction at the previous solve's ``ṡ``."""
    arm = prob.arm
    q, qs = arm.full(path(s)), path(s, 1)
    J = pin.computeFrameJacobian(prob.model, prob.data, q, arm.robot.tcp_frame,
                                 pin.LOCAL_WORLD_ALIGNED)  # fmt: skip
    F = prob.task.world_wrench(int(prob.step_at(np.array([s]))[0]),
                               prob.data.oMf[arm.robot.tcp_frame].rotation)  # fmt: skip
    c = prob.coulomb * moving_sign(qs) + (J.T @ F)[arm.arm]
    if prob.sd_prev is not None:
        c = c + prob.viscous * qs * np.interp(s, *prob.sd_prev)
    return c


def test_cached_custom_term_equals_the_direct_one() -> None:
    prob = _door_problem()
    sd = (prob.grid, np.linspace(0.1, 1.0, prob.grid.size))
    checked = 0
    for sd_prev in (None, sd):
        prob.sd_prev = sd_prev
        for g in prob.grid[::5]:
            np.testing.assert_array_equal(prob.custom(prob.path, g),
                                          _custom_uncached(prob, prob.path, g))  # fmt: skip
            checked += 1
        off = 0.5 * (prob.grid[1] + prob.grid[2])  # not a grid point: computed directly
        np.testing.assert_array_equal(prob.custom(prob.path, off),
                                      _custom_uncached(prob, prob.path, off))  # fmt: skip
    assert checked > 300
    assert np.abs(prob._custom_table()[1]).max() > 0.1  # the wrench and friction are there


def test_remembered_inverse_dynamics_equals_rnea(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """``_Problem.inv_dyn`` computes each (q, q', q'') once per path and returns the very
    values ``pin.rnea`` gives (a fresh copy each time), so two solves give the same scaling."""
    import pinocchio as pin

    from flexauto.synthesis import timing

    prob = _door_problem()
    arm = prob.arm
    g = prob.grid[::40]
    q, qs, qss = prob.path(g), prob.path(g, 1), prob.path(g, 2)
    data = prob.model.createData()
    calls: list[int] = []
    rnea = pin.rnea

    def counted(*args):  # type: ignore[no-untyped-def]
        calls.append(1)
        return rnea(*args)

    monkeypatch.setattr(timing.pin, "rnea", counted)
    for _ in range(2):
        for i in range(g.size):
            got = prob.inv_dyn(q[i], qs[i], qss[i])
            full = rnea(prob.model, data, arm.full(q[i]), timing._pad(arm, qs[i]),
                        timing._pad(arm, qss[i]))  # fmt: skip
            np.testing.assert_array_equal(got, full[arm.arm])
            got[:] = np.nan  # the caller owns its copy
    assert len(calls) == g.size  # the second pass was remembered
    first = prob.solve(0.9)
    second = prob.solve(0.9)
    assert first is not None and second is not None
    np.testing.assert_array_equal(first[1], second[1])
