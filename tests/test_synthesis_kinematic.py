"""The kinematic stage keeps a branch the collision stage passes when one of its starts has one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.limit_margin import CLIK_MARGIN, limit_margin
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, CandidateArm, Elimination
from flexauto.synthesis.collision import CollisionStage
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.pipeline import EvalContext, evaluate
from flexauto.synthesis.task import SynthesisTask, scenes_dir

FIX = Path(__file__).parent / "fixtures" / "control"
# The first complete branch of its 12 starts hits the floor at the first waypoint (m2_link,
# 49.9 mm); the 4th and 7th are free. Until the kinematic stage asked the collision stage, the
# shipped door synthesis eliminated it at collision; it is now the door's best (4.606 s).
FREE_LATER = ("base", "pb145", "link350", "link350", "link350", "pb145", "link350", "pb115", "pen")
# Every one of its 4 complete branches collides.
ALL_COLLIDE = ("base", "pb145", "link350", "pb145", "link350", "link350", "link350", "pb115", "pen")


@pytest.fixture(scope="module")
def door() -> tuple[SynthesisTask, ModuleLibrary]:
    task = SynthesisTask.from_files(FIX / "door_traj.npz", scenes_dir() / "door" / "task.toml")
    return task, ModuleSet.load("lwa4p_paper", ee="pen").library


def _kept(stage: KinematicStaticStage, names: tuple[str, ...], door: tuple) -> object:
    task, library = door
    out = stage.apply([Candidate(names)], task, library)
    return out.survivors[0] if out.survivors else out.eliminated[0]


def test_a_free_branch_after_a_colliding_one_is_kept(door: tuple) -> None:
    task, library = door
    collision = CollisionStage()
    first = _kept(KinematicStaticStage(), FREE_LATER, door)
    assert isinstance(first, Candidate)  # without the collision test: the first branch ...
    assert "hits scene body world" in collision.check(first, task, library)  # ... collides
    kept = _kept(KinematicStaticStage(collision=collision), FREE_LATER, door)
    assert isinstance(kept, Candidate)
    assert CollisionStage().check(kept, task, library) == ""  # judged afresh: free
    assert (kept.q_path != first.q_path).any()  # another branch
    res = evaluate(EvalContext(task, str(library.root), bool(library.repairs)), FREE_LATER)
    assert not isinstance(res, Elimination), res  # feasible through every stage
    report = check_assembly(Assembly.from_names(FREE_LATER, library), library, task)
    assert report.collision == "" and report.branch == ""


def test_when_every_branch_collides_the_first_ones_reason_eliminates(door: tuple) -> None:
    task, library = door
    first = _kept(KinematicStaticStage(), ALL_COLLIDE, door)
    assert isinstance(first, Candidate)
    why = CollisionStage().check(first, task, library)
    assert why.startswith("self-collision")
    out = _kept(KinematicStaticStage(collision=CollisionStage()), ALL_COLLIDE, door)
    assert isinstance(out, Elimination)
    assert (out.stage, out.reason) == ("collision", why)  # what the collision stage said
    report = check_assembly(Assembly.from_names(ALL_COLLIDE, library), library, task)
    assert report.collision == why and report.branch == "" and not report.feasible


def test_a_branch_inside_the_runs_limit_margin_is_passed_over(door: tuple) -> None:
    """A kept branch keeps out of the CLIK's limit margin (the run clips its reference there):
    with a margin that puts the default branch's nearest joint inside, the stage keeps another
    branch that keeps out, or eliminates the candidate naming the margin."""
    task, library = door
    arm = CandidateArm.for_task(Assembly.from_names(FREE_LATER, library), task)
    kept = _kept(KinematicStaticStage(), FREE_LATER, door)
    assert isinstance(kept, Candidate)
    q = kept.q_path[:, arm.arm]  # (k, n)
    room = np.minimum(q - arm.lower, arm.upper - q)  # (k, n)
    margin = limit_margin(arm.lower, arm.upper, *CLIK_MARGIN)
    assert (room >= margin).all()  # the shipped margin: the kept branch keeps out of it
    cap = float(room.min()) + 0.01  # a margin the kept branch's nearest joint lies inside
    out = _kept(KinematicStaticStage(margin=(cap, 0.49)), FREE_LATER, door)
    wide = limit_margin(arm.lower, arm.upper, cap, 0.49)
    if isinstance(out, Candidate):
        q2 = out.q_path[:, arm.arm]
        assert (np.minimum(q2 - arm.lower, arm.upper - q2) >= wide).all()
        assert (q2 != q).any()
    else:
        assert out.stage == "kinematic+static"
        assert out.reason.startswith("branch within the run's limit margin"), out.reason
