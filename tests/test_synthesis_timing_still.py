"""Paths that stand still are time-scaled (flexauto.synthesis.timing._still).

Where no arm joint and no finger moves (a hold: the hand waits before a grasp), ``q'(s) = 0``
and toppra's seidel solver called the path uncontrollable; so it did where joints moved by
their IK noise only (an arm moving just its prismatic joint). Holds are cut out of the path
(the time-optimal law passes them in no time, the task's time jumps over them) and
coordinates that never move beyond ``STILL`` are held fixed; paths without either are scaled
bit for bit as before (tests/test_synthesis_timing*.py, the shipped scenes' rankings)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from module_dbs import primitive_modules, reach_task, write_db, write_kit

from flexauto.assembly.assembly import Assembly
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, CandidateArm
from flexauto.synthesis.expensive import EvalContext, evaluate
from flexauto.synthesis.kinematic import KinematicStaticStage
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.timing import STILL, TimeScalingStage, _still
from flexauto.task_toml import read_task_toml

ROOT = Path(__file__).resolve().parents[1]
BEST = ("base", "pb145", "link350", "link350", "link350", "pb145", "link350", "pb115", "gripper")


def test_still_holds_unmoving_coordinates_and_flags_holds() -> None:
    t = np.linspace(0.0, 1.0, 7)[:, None]
    moving = np.column_stack([t, t**2])  # (7, 2): no hold, nothing unmoving
    cols, still = _still(moving)
    assert cols is moving and not still.any()
    noisy = np.column_stack([t, 1.0 + 1e-8 * np.sin(9 * t), 2.0 + 2e-16 * t])
    cols, still = _still(noisy)
    assert np.all(cols[:, 1] == noisy[0, 1])  # IK noise: held at its first value
    np.testing.assert_array_equal(cols[:, [0, 2]], noisy[:, [0, 2]])  # rounding: left as is
    held = np.vstack([moving[:3], moving[2:3] + 0.5 * STILL, moving[3:]])  # a hold at step 2
    assert np.flatnonzero(_still(held)[1]).tolist() == [2]


def _ground_truth_task() -> SynthesisTask:
    """The scene generator's own pick-and-place motion for the shipped frames (8 s, a grip
    step at s = 0.22 and 0.78, each inside a hold where neither arm nor fingers move)."""
    spec = importlib.util.spec_from_file_location("make_scenes", ROOT / "tools" / "make_scenes.py")
    assert spec is not None and spec.loader is not None
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    s = np.linspace(0.0, 1.0, 200)
    m = gen.pp_motion(gen.PICK_SHIPPED, gen.PLACE_SHIPPED)(s)
    cfg = ROOT / "scenes" / "pick_place" / "task.toml"
    return SynthesisTask.from_arrays(gen.PP_DURATION * s, m["position"], m["quaternion"],
                                     read_task_toml(cfg), grip=m["grip"], root=cfg.parent,
                                     source="ground truth")  # fmt: skip


@pytest.mark.slow
def test_the_ground_truth_pick_and_place_motion_is_scaled() -> None:
    task = _ground_truth_task()
    library = ModuleSet.load("lwa4p_paper", ee="gripper").library
    ranked = evaluate(EvalContext(task, str(library.root), bool(library.repairs)), BEST)
    assert isinstance(ranked, Candidate), ranked  # was: no time scaling meets the limits
    traj = ranked.trajectory
    assert traj is not None
    tt = traj["task_time"]
    # the four holds (0.64 s of task time each) are passed in no time: the task time jumps
    jumps = np.diff(tt)[np.diff(traj["t"]) > 0]
    assert np.sum(jumps > 0.5) == 4 and np.all(np.diff(tt) >= 0.0)
    assert 4.0 < traj["t"][-1] < 8.0  # 5.91 s on the paper's kit
    # the ranked joint path puts the tcp where the task is at the law's task time
    arm = CandidateArm.for_task(Assembly.from_names(BEST, library), task).model
    tcp = np.array([arm.tcp_pose(q[arm.arm]).translation for q in traj["q"]])
    want = np.column_stack([np.interp(tt, task.t, task.position[:, k]) for k in range(3)])
    assert np.linalg.norm(tcp - want, axis=1).max() < 1e-3  # 0.29 mm
    # and the grip still changes at the fingers' pace: no jump of the grip on the law
    grip = np.interp(tt, task.t, task.grip)
    assert np.abs(np.diff(grip)).max() < 0.05


def test_an_arm_moving_only_its_slide_is_scaled(tmp_path: Path) -> None:
    db = write_db(tmp_path / "modules.json", primitive_modules())
    kit = write_kit(tmp_path / "kit.toml", db,
                    dict(plinth=1, swivel=1, knee=2, slide=1, tube=1, nib=1))  # fmt: skip
    names = ("plinth", "swivel", "knee", "tube", "knee", "slide", "nib")
    library = ModuleSet.load(kit).library
    traj, toml = reach_task(tmp_path / "task", names, library, (0.3, 0.4, 0.5, 0.02),
                            (0.0, 0.0, 0.0, 0.05))  # fmt: skip
    task = SynthesisTask.from_files(traj, toml)
    (cand,) = KinematicStaticStage().apply([Candidate(names)], task, library).survivors
    assert cand.q_path is not None
    arm = CandidateArm.for_task(Assembly.from_names(names, library), task)
    qa = cand.q_path[:, arm.arm]
    span = qa.max(axis=0) - qa.min(axis=0)
    assert np.all((span[:3] > 1e-12) & (span[:3] < STILL))  # the other joints: IK noise only
    scaled = TimeScalingStage().scale(cand, task, library)
    assert isinstance(scaled, Candidate), scaled  # was: no time scaling meets the limits
    q = scaled.trajectory["q"][:, arm.arm]  # type: ignore[index]
    assert np.all(q[:, :3] == qa[0, :3])  # held, their noise not scaled
    assert q[-1, 3] - q[0, 3] == pytest.approx(0.05, abs=1e-6)
