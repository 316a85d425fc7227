"""The time-scaling stage's per-path table of toppra's custom term equals the term computed
directly at every grid point, with and without the viscous re-solve's ``ṡ``."""

from __future__ import annotations

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, CandidateArm
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import _Problem


def test_cached_custom_term_equals_the_direct_one() -> None:
    task = SynthesisTask.from_scene("door")
    s = ModuleSet.load("lwa4p_paper", ee="pen")
    names = ("base", "pb145", "link350", "pb115", "link350", "pb145", "pen")
    cand = KinematicStaticStage()._one(Candidate(names), task, s.library)
    assert isinstance(cand, Candidate) and cand.q_path is not None
    arm = CandidateArm.for_task(Assembly.from_names(names, s.library), task)
    prob = _Problem(arm, task, cand.q_path, 0.0)
    sd = (prob.grid, np.linspace(0.1, 1.0, prob.grid.size))
    checked = 0
    for sd_prev in (None, sd):
        prob.sd_prev = sd_prev
        for g in prob.grid[::5]:
            np.testing.assert_array_equal(prob.custom(prob.path, g),
                                          prob._custom_uncached(prob.path, g))  # fmt: skip
            checked += 1
        off = 0.5 * (prob.grid[1] + prob.grid[2])  # not a grid point: computed directly
        np.testing.assert_array_equal(prob.custom(prob.path, off),
                                      prob._custom_uncached(prob.path, off))  # fmt: skip
    assert checked > 300
    assert np.abs(prob._custom_table()[1]).max() > 0.1  # the wrench and friction are there
