"""The time scaling waits for the gripper: its fingers are path coordinates with their own
speed limits (flexauto.synthesis.timing._fingers), so a tcp held still at a grasp while the
grip changes is scaled (it was refused: q'(s) = 0 there) and the ranked law takes at least
as long through each grip change as the fingers need."""

from __future__ import annotations

import numpy as np
import pytest

from flexauto.assembly.arm import VELOCITY_FRACTION
from flexauto.assembly.assembly import Assembly
from flexauto.modules.sets import ModuleSet
from flexauto.pbd.events import HIGH, LOW
from flexauto.synthesis.candidate import Candidate, CandidateArm
from flexauto.synthesis.expensive import EvalContext, evaluate
from flexauto.synthesis.task import SynthesisTask

BEST = ("base", "pb145", "link350", "link350", "link350", "pb145", "link350", "pb115", "gripper")

pytestmark = pytest.mark.slow


def test_a_held_grasp_is_scaled_at_the_fingers_pace() -> None:
    task = SynthesisTask.from_scene("pick_place")  # reproduced through task.toml's events
    assert task.grip is not None
    changing = (task.grip > LOW) & (task.grip < HIGH)
    # the tcp stands still over the grip changes (the reproduction honours the events)
    held = np.linalg.norm(np.diff(task.position, axis=0), axis=1)[changing[1:] & changing[:-1]]
    assert held.size > 20 and held.max() < 1e-12
    library = ModuleSet.load("lwa4p_paper", ee="gripper").library
    ranked = evaluate(EvalContext(task, str(library.root), bool(library.repairs)), BEST)
    assert isinstance(ranked, Candidate), ranked  # was: no time scaling meets the limits
    traj = ranked.trajectory
    assert traj is not None
    arm = CandidateArm.for_task(Assembly.from_names(BEST, library), task).model
    fingers = arm.grippers
    span = float(np.max(arm.upper[fingers] - arm.lower[fingers]))
    speed = float(np.min(arm.velocity[fingers]))
    grip = np.interp(traj["task_time"], task.t, task.grip)  # the grip on the ranked law
    finger_speed = span * np.abs(np.gradient(grip, traj["t"]))  # [m/s]
    assert finger_speed.max() <= VELOCITY_FRACTION * speed * 1.05
    # each change of the grip lasts at least the fingers' travel at their limit
    steps = np.flatnonzero(changing)
    parts = np.split(steps, np.flatnonzero(np.diff(steps) > 1) + 1)
    assert len(parts) == 2  # the grasp and the release
    for part in parts:
        g0, g1 = task.grip[part[0]], task.grip[part[-1]]
        inside = (traj["task_time"] >= task.t[part[0]]) & (traj["task_time"] <= task.t[part[-1]])
        t = traj["t"][inside]
        assert t[-1] - t[0] >= abs(g1 - g0) * span / (VELOCITY_FRACTION * speed) * 0.95
    assert 4.0 < traj["t"][-1] < 8.0  # the ranked duration (5.55 s on the paper's kit)
