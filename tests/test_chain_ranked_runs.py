"""What synthesis ranks is what runs; ``check`` and ``run`` give one collision verdict.

For the door and pick-and-place, on the shipped task frames and on two new contexts each (the
frames perturbed, the task reproduced by the learned model): one assembly is ranked by the
synthesis' expensive stages (:func:`flexauto.synthesis.pipeline.evaluate`), checked with
``check_assembly`` and run closed loop with the ranked time law. The run's task duration is
within 2 % of the ranked duration, it starts from the ranked start configuration, and its
collision outcome (the one rule set on every measured configuration) equals ``check``'s.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.control import RunOptions, run_task
from flexauto.demos.demoset import DemoSet
from flexauto.geometry import SE3
from flexauto.modules.sets import ModuleSet
from flexauto.pbd import TaskModel
from flexauto.synthesis.candidate import Elimination
from flexauto.synthesis.closed_loop import ranked_law
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.pipeline import EvalContext, evaluate
from flexauto.synthesis.task import SynthesisTask, scenes_dir

pytestmark = pytest.mark.slow

ROBOT = {"door": "pen", "pick_place": "gripper"}
ARM = "base,pb145,link350,pb115,link350,pb145,"
# the assemblies synthesis ranks best for the shipped scenes (the 6-DOF arm for the door, the
# longer one the pick-and-place synthesis chooses)
SEQUENCE = {
    "door": ARM + "pen",
    "pick_place": "base,pb145,link350,link350,link350,pb145,link350,pb115,gripper",
}


def _rot_z(deg: float) -> np.ndarray:
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# (dx, dy [m], yaw [deg]) applied to every task frame of the shipped situation
CONTEXTS = {
    "door": {"shipped": (0.0, 0.0, 0.0), "moved": (-0.02, 0.0, -3.0), "turned": (0.0, -0.02, -4.0)},
    "pick_place": {
        "shipped": (0.0, 0.0, 0.0),
        "moved": (0.01, 0.0, 2.0),
        "turned": (0.0, -0.02, -4.0),
    },
}


@functools.cache
def _task_model(scene: str) -> TaskModel:
    return TaskModel.fit(DemoSet.from_folder(scenes_dir() / scene / "demos"))


def _context(scene: str, model: TaskModel, name: str, folder: Path) -> Path:
    doc = json.loads((scenes_dir() / scene / "frames.json").read_text())["frames"]
    dx, dy, yaw = CONTEXTS[scene][name]
    frames = {}
    for n, f in doc.items():
        T = SE3.from_pos_quat(f["position"], f["quaternion"])
        frames[n] = SE3(_rot_z(yaw) @ T.rotation, T.translation + np.array([dx, dy, 0.0]))
    traj = model.reproduce(frames, samples=200, duration=8.0)
    return traj.save(folder / f"{scene}_{name}.npz")


def _rank_check_run(scene: str, traj: Path) -> dict[str, Any]:
    module_set = ModuleSet.load("lwa4p_paper", ee=ROBOT[scene])
    library = module_set.library
    task = SynthesisTask.from_files(traj, scenes_dir() / scene / "task.toml")
    names = tuple(SEQUENCE[scene].split(","))
    ranked = evaluate(EvalContext(task, str(library.root), bool(library.repairs)), names)
    assembly = Assembly.from_names(names, library)
    report = check_assembly(assembly, library, task)
    out: dict[str, Any] = {"check": report}
    if isinstance(ranked, Elimination):
        out["ranked"] = ranked
        return out
    tr = ranked.trajectory
    assert tr is not None
    law = ranked_law(tr, task)
    assert law.mismatch(task.t, task.position) < 1e-9
    result = run_task(assembly, traj, scene=scene, options=RunOptions(time_law=law))
    out.update(ranked=ranked, run=result.metrics, duration=float(ranked.metrics["duration"]))
    return out


@pytest.fixture(scope="session")
def outcome(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str, str], dict[str, Any]]:
    """Ranked, checked and run once per (scene, context), on the worker that needs it."""
    folder = tmp_path_factory.mktemp("contexts")

    @functools.cache
    def get(scene: str, name: str) -> dict[str, Any]:
        return _rank_check_run(scene, _context(scene, _task_model(scene), name, folder))

    return get


@pytest.mark.parametrize("scene", sorted(ROBOT))
@pytest.mark.parametrize("context", ["shipped", "moved", "turned"])
def test_check_and_run_agree_and_the_ranked_timing_runs(
    outcome: Callable[[str, str], dict[str, Any]], scene: str, context: str
) -> None:
    o = outcome(scene, context)
    assert not isinstance(o["ranked"], Elimination), o["ranked"]
    run = o["run"]
    # one collision verdict: check's along the ranked joint path, the run's on every tick
    assert bool(o["check"].collision) == bool(run["collision_ticks"]), (
        o["check"].collision, run["collision"],
    )  # fmt: skip
    # what synthesis ranks is what runs: its duration (2 %), from its start
    assert run["task_duration_s"] == pytest.approx(o["duration"], rel=0.02), run["retime"]
    assert run["retime"]["factor"] == 1.0 and run["retime"]["limit"] == ""
    assert run["time_law"]["from_ranked_start"]
    assert run["tracking"]["position_error_mm"]["max"] < 2.0
    # no joint torque clipped (the ranking keeps 90 % of each peak torque)
    assert max(run["torque"]["peak_over_limit"]) < 0.95
    if scene == "door":
        # on the ranked (fast) timing as well as the old stretched one: the pen's sliding
        # friction, held by the joint loop (k_v), and the contact plan's depth while pressing
        assert run["tracking"]["position_error_mm"]["rms"] <= 0.22
        force = run["contact_force"]
        assert abs(force["mean_n"] - 20.0) < 0.5 and force["fraction_within"] == 1.0
        # (where the pen reaches and leaves its depth the reference is rounded up to ~0.9 mm
        # shallower, control/press_blend.py: the 1 N/mm spring's force then dips ~0.9 N)
        assert force["min_n"] >= 18.5 and force["max_n"] <= 22.2


@pytest.mark.parametrize("scene", sorted(ROBOT))
@pytest.mark.parametrize("context", ["shipped", "moved", "turned"])
def test_check_gives_the_stages_verdict_duration_and_law(
    outcome: Callable[[str, str], dict[str, Any]], scene: str, context: str
) -> None:
    """``flexauto check`` runs the time scaling and the dynamics replay too: its duration and
    joint trajectory are the ones synthesis ranks (and ``run`` runs by default), bit for bit."""
    o = outcome(scene, context)
    check, ranked = o["check"], o["ranked"]
    assert check.feasible and check.timing == ""
    assert check.duration == o["duration"]
    assert check.trajectory is not None and ranked.trajectory is not None
    for key in ("t", "q", "task_time"):
        assert np.array_equal(check.trajectory[key], ranked.trajectory[key]), key


def test_a_run_that_must_go_slower_says_which_limit_and_by_how_much() -> None:
    from flexauto.control.time_law import TimeLaw

    fixture = Path(__file__).parent / "fixtures" / "control" / "door_traj.npz"
    assembly = Assembly.from_string(ARM + "pen")
    fast = TimeLaw.uniform(2.5)  # the door path in 2.5 s: beyond the joints' speed
    result = run_task(assembly, fixture, scene="door", options=RunOptions(time_law=fast))
    m = result.metrics
    retime = m["retime"]
    assert retime["factor"] > 1.05
    assert retime["limit"].startswith("velocity of joint m") and "slower" in retime["limit"]
    assert m["task_duration_s"] == pytest.approx(2.5 * retime["factor"], rel=1e-3)
    assert m["start_plan"]["speed_ratio"] <= 0.85 + 1e-6
