"""Synthesis over a real module database (a reduced IMPROV inventory, the door task):
pruned search vs brute force through every stage, check, run and the closed loop on the best
(what synthesis calls feasible runs), pool vs Ray, and an interrupted run resumed from its
partial results."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.enumerate import iter_assemblies
from flexauto.cli import main
from flexauto.errors import SynthesisError
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, Elimination
from flexauto.synthesis.executor import LocalExecutor
from flexauto.synthesis.journal import Journal, read_journal
from flexauto.synthesis.pipeline import EvalContext, evaluate, synthesize
from flexauto.synthesis.report import result_json
from flexauto.synthesis.search import PrunedSearch
from flexauto.synthesis.task import SynthesisTask, scenes_dir

pytestmark = pytest.mark.slow
FIX = Path(__file__).resolve().parent / "fixtures" / "control"
TRAJ = FIX / "door_traj.npz"
TASK = scenes_dir() / "door" / "task.toml"
# conftest's improv_inventory: PB21-23, L1, L4, L2, L3 (3 joints, 3 links, 1 flange), the
# paper's rule of no two joints in a row (390 candidates; 144 pass DOF, COMPLETE also the
# rest collision and wrist reach cuts, elbows included; 2 feasible).
COMPLETE = 40


@pytest.fixture(scope="module")
def inventory(improv_inventory: Path) -> Path:
    return improv_inventory


@pytest.fixture(scope="module")
def task() -> SynthesisTask:
    return SynthesisTask.from_files(TRAJ, TASK)


@pytest.fixture(scope="module")
def pool_run(inventory: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "out"
    code = main(["synthesize", "--task", str(TRAJ), "--task-config", str(TASK),
                 "--modules", str(inventory), "--out", str(out), "--workers", "2",
                 "--closed-loop", "0", "--quiet"])  # fmt: skip
    # A feasible best: 2 of the COMPLETE candidates pass every stage (a kit with none
    # feasible names the stage instead: test_module_db_with_inventory_none_feasible).
    assert code == 0
    doc = json.loads((out / "synthesis.json").read_text())
    assert doc["best"] is not None and (out / "best").is_dir()
    assert len(doc["ranking"]) == doc["funnel"][-1]["survived"] == 2
    assert not Path(f"{out}.partial.jsonl").exists()  # finished: nothing to resume
    return out


def test_outputs_report_the_search(pool_run: Path) -> None:
    doc = json.loads((pool_run / "synthesis.json").read_text())
    search = doc["search"]
    assert search["rule_candidates"] == doc["candidates"] == 390
    assert search["complete"] == COMPLETE and search["explored"] > search["complete"]
    assert 0 < search["visited"] < search["explored"]  # PB21 and PB22 are twins: walked once
    assert search["cuts"]["dof"] > 0 and search["cuts"]["connector"] > 0
    # Each cut candidate is charged to the cut that removed it in the walk (DOF-short ones
    # below a prefix that collides at rest go to rest collision; the elbow test of the wrist
    # reach cut takes 6 whose chain of joint centres cannot bend to the waypoints).
    cut = search["eliminated_by_stage"]
    assert cut["dof"] == 105 and cut["rest collision"] == 239 and cut["wrist reach"] == 6
    assert cut["tcp collision"] == 0  # nothing the tcp carries is in the door at every turn
    assert sum(cut.values()) == 390 - search["complete"]
    funnel = {f["stage"]: f for f in doc["funnel"]}
    assert funnel["rest collision"]["entered"] == 390 - 105
    assert funnel["kinematic+static"]["entered"] == COMPLETE
    assert doc["top10"][0]["assembly"] == doc["best"] == doc["ranking"][0]["assembly"]
    assert len(doc["top10"]) == min(10, len(doc["ranking"]))
    timings = json.loads((pool_run / "timings.json").read_text())
    # PB21 and PB22 are twins: a twin evaluated in the same worker after the other takes its
    # kinematic+static and collision outcome (synthesis/twins.py), untimed
    assert 0 < timings["kinematic+static"]["n"] <= COMPLETE and timings["search"]["n"] > 0
    assert doc["ranking_truncated"] is False
    report = (pool_run / "report.md").read_text()
    assert "![funnel](funnel.png)" in report and "| cut | branches |" in report
    assert f"Best: `{doc['best']}`" in report and "No feasible assembly" not in report
    assert (pool_run / "funnel.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_pruned_equals_brute_force_through_every_stage(
    pool_run: Path, inventory: Path, task: SynthesisTask
) -> None:
    """Brute force runs the expensive stages on every candidate the rules allow; those the
    search cut must all fail, so both find the same feasible set and the same best."""
    doc = json.loads((pool_run / "synthesis.json").read_text())
    kit = ModuleSet.load(inventory, ee="pen")
    streamed = {
        ",".join(n) for n in PrunedSearch(kit, task, rest=True, wrist=True, tcp=True).stream()
    }
    cut = [n for n in iter_assemblies(kit) if ",".join(n) not in streamed]
    assert len(cut) == 390 - COMPLETE
    ctx = EvalContext(task, str(kit.library.root), True)
    outcomes = list(LocalExecutor(2).map(evaluate, ctx, cut))
    assert all(isinstance(o, Elimination) for o in outcomes)
    # DOF-short ones fail IK; those colliding at rest fail IK or, at the latest, collision
    assert {o.stage for o in outcomes} == {"kinematic+static", "collision"}
    feasible = {r["assembly"] for r in doc["ranking"]}
    assert (doc["best"] in feasible) if feasible else doc["best"] is None


def test_check_and_run_the_best(pool_run: Path, inventory: Path, tmp_path: Path, capsys) -> None:
    """``check`` and ``run`` on the best agree with synthesis: feasible, and it runs (exit 0:
    no guard, no collision, torques within the limits) on the ranked time law, tracking
    within millimetres. Its direct start-up move from rest would sweep the pen through the
    door; the run takes the route the planner found around it (the one synthesis checked)."""
    doc = json.loads((pool_run / "synthesis.json").read_text())
    best = pool_run / "best"
    assert json.loads((best / "assembly.json").read_text())["library"].endswith(".toml")
    code = main(["check", "--robot", str(best), "--task", str(TRAJ), "--task-config", str(TASK)])
    by_robot = capsys.readouterr().out
    assert code == 0 and by_robot.startswith(f"{doc['best']}: feasible"), by_robot
    seq = json.loads((best / "assembly.json").read_text())["sequence"]
    code = main(["check", "--sequence", seq, "--modules", str(inventory), "--task", str(TRAJ),
                 "--task-config", str(TASK)])  # fmt: skip
    assert code == 0 and capsys.readouterr().out == by_robot
    out = tmp_path / "run"
    code = main(["run", "--robot", str(best), "--task", str(TRAJ), "--scene", "door",
                 "--backend", "sim", "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0, text
    run = json.loads((out / "run.json").read_text())
    assert run["sequence"] == seq == doc["best"] and (out / "log.npz").stat().st_size > 0
    assert run["fault"] == "" and run["collision"] == "" and not run["torque"]["above_limit"]
    assert run["start_plan"]["feasible"] and run["start_plan"]["via"]  # routed around the door
    assert run["time_law"]["from_ranked_start"] and run["retime"]["factor"] == 1.0
    ranked = doc["ranking"][0]["duration"]
    assert run["task_duration_s"] == pytest.approx(ranked, rel=0.02)
    err = run["tracking"]["position_error_mm"]
    assert 0.0 < err["rms"] <= err["max"] < 3.0, err  # 0.79 / 1.53 mm on 2026-12-15


def test_synthesis_routes_the_start_up_move_as_the_run_does(
    pool_run: Path, inventory: Path, task: SynthesisTask, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The best's direct move from rest collides with the door: synthesis' collision stage
    passes it only because the run's router finds a way around; without one it names it."""
    from flexauto.control import startup
    from flexauto.synthesis.collision import CollisionStage
    from flexauto.synthesis.kinematic import KinematicStaticStage

    doc = json.loads((pool_run / "synthesis.json").read_text())
    kit = ModuleSet.load(inventory, ee="pen")
    cand = Candidate(tuple(doc["best"].split(",")))
    (cand,) = KinematicStaticStage().apply([cand], task, kit.library).survivors
    assert CollisionStage().check(cand, task, kit.library) == ""
    monkeypatch.setattr(startup, "_candidate_vias", lambda *args: iter(()))
    why = CollisionStage().check(cand, task, kit.library)
    assert "hits scene body door" in why
    assert why.endswith("on the start-up move from rest (no route around it found)")


def test_ranking_and_run_use_the_limits_of_modules_json(pool_run: Path, improv_db: Path) -> None:
    """The limits the ranked time law was scaled within, and that the run guards, are the
    database's own per joint (rad/s, rad/s^2, N m), with the shared margins."""
    from flexauto.assembly.arm import TORQUE_FRACTION, VELOCITY_FRACTION
    from flexauto.assembly.robot_dir import load_robot
    from flexauto.control.model import ControlModel
    from flexauto.synthesis.candidate import CandidateArm
    from flexauto.synthesis.timing import enforced_limits

    db = {j["ID"]: j["limits"] for m in json.loads(improv_db.read_text())["modules"]
          for j in m.get("joints", [])}  # fmt: skip
    assembly, _ = load_robot(pool_run / "best")
    arm = ControlModel.from_assembly(assembly)  # what the run's controller and guards use
    ids = [name.split("_", 1)[1] for name in arm.names]  # m<k>_<joint ID>
    v, a, tau = (np.array([db[i][k] for i in ids]) for k in ("velocity", "acceleration",
                                                              "peakTorque"))  # fmt: skip
    assert np.array_equal(arm.arm_velocity, v) and np.array_equal(arm.arm_acceleration, a)
    assert np.array_equal(arm.arm_peak_torque, tau)
    ranked = enforced_limits(CandidateArm.build(assembly))
    assert np.allclose(ranked[0], VELOCITY_FRACTION * v) and np.allclose(ranked[1], a)
    assert np.allclose(ranked[2], TORQUE_FRACTION * tau)
    law = np.load(pool_run / "best" / "joint_trajectory.npz")
    cols = [list(law["joint_names"]).index(n) for n in arm.names]
    assert np.all(np.abs(law["qd"][:, cols]) <= VELOCITY_FRACTION * v * (1 + 1e-6))
    assert np.all(np.abs(law["tau"][:, cols]) <= TORQUE_FRACTION * tau * (1 + 1e-3))


def test_the_closed_loop_passes_the_best_it_returns(
    pool_run: Path, inventory: Path, tmp_path: Path
) -> None:
    """``--closed-loop 2`` (default tolerance, 1 mm) runs the best in the twin and keeps it
    (0.45 mm RMS / 0.86 mm max on 2026-12-15)."""
    doc = json.loads((pool_run / "synthesis.json").read_text())
    out = tmp_path / "cl"
    code = main(["synthesize", "--task", str(TRAJ), "--task-config", str(TASK),
                 "--modules", str(inventory), "--out", str(out), "--workers", "2",
                 "--closed-loop", "2", "--quiet"])  # fmt: skip
    assert code == 0
    got = json.loads((out / "synthesis.json").read_text())
    assert got["best"] == doc["best"]
    closed = got["closed_loop"][got["best"]]
    assert not closed["eliminated"]
    assert 0.0 < closed["rms_position_error_mm"] <= closed["max_position_error_mm"] <= 1.0
    funnel = got["funnel"][-1]
    # the best tracks, so the other feasible one is not run
    assert (funnel["stage"], funnel["entered"], funnel["eliminated"]) == ("closed loop", 1, 0)
    assert (funnel["not_run"], funnel["not_run_reason"]) == (
        1,
        "ranked below the best, which tracks",
    )


def test_a_redundant_kit_arm_presses_on_the_branch_it_runs(tmp_path: Path, capsys) -> None:
    """The best a 90 s synthesis over the whole improv_kit found (8 joints, ranked at 0.42 of
    the task's time) runs: the press calibration holds the pen on the branch the run follows
    (one IK from the start to the raw task's pose landed on another branch, in collision: it
    measured 0 N, the depth was clamped 20 mm deeper and the pen hit the door at 611 N)."""
    robot, out = tmp_path / "robot", tmp_path / "run"
    seq = "1,21,4,22,5,23,6,29,15,7,101,pen"
    assert main(["assemble", "--modules", "improv_kit", "--sequence", seq, "--out",
                 str(robot)]) == 0  # fmt: skip
    code = main(["run", "--robot", str(robot), "--task", str(TRAJ), "--scene", "door",
                 "--backend", "sim", "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0 and "ranked now for this task" in text, text
    run = json.loads((out / "run.json").read_text())
    assert run["fault"] == "" and run["collision"] == ""
    assert 15.0 < run["press"]["held_force_n"] < 20.0 and run["press"]["correction_mm"] < 5.0
    assert 18.0 < run["contact_force"]["mean_n"] < 22.0
    err = run["tracking"]["position_error_mm"]
    assert err["max"] < 2.0, err  # 0.22 mm RMS / 0.53 mm max on 2026-12-15


def test_ray_then_an_interrupted_run_resumed(
    pool_run: Path, inventory: Path, task: SynthesisTask, tmp_path: Path
) -> None:
    ray = pytest.importorskip("ray", reason="ray is in the dev extra")
    from flexauto.synthesis.executor import RayExecutor

    kit = ModuleSet.load(inventory, ee="pen")
    expected = (pool_run / "synthesis.json").read_text()
    journal = tmp_path / "partial.jsonl"
    try:
        result = synthesize(task, kit, executor=RayExecutor(workers=2), journal=journal)
    finally:
        ray.shutdown()
    assert json.dumps(result_json(result, task, kit), indent=2) == expected
    lines = journal.read_text().splitlines()
    assert len(lines) == 1 + COMPLETE
    # Interrupted after 30 outcomes, the last line cut short.
    journal.write_text("\n".join(lines[:31]) + "\n" + lines[31][:20])
    resumed = synthesize(task, kit, executor=LocalExecutor(2), journal=journal, resume=True)
    assert resumed.resumed == 30
    # the 10 left are evaluated (twins sent together share kinematic+static: not timed)
    assert 0 < resumed.stage_times["kinematic+static"][0] <= COMPLETE - 30
    assert json.dumps(result_json(resumed, task, kit), indent=2) == expected
    if resumed.best is not None:  # its arrays were not in the journal: evaluated again
        assert resumed.feasible[resumed.best].trajectory is not None


def test_journal_of_another_run_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "p.jsonl"
    log = Journal(path, {"task": "door", "module_set": "a"}, append=False)
    log.record(Elimination("1,21,12,pen", "kinematic+static", "pose not reached"))
    log.record(Candidate(("1", "21", "12", "pen"), metrics={"duration": 2.5, "x": [1]}))
    log.close()
    got = read_journal(path, {"task": "door", "module_set": "a"})
    assert isinstance(got["1,21,12,pen"], Candidate)  # the later line wins
    assert got["1,21,12,pen"].metrics == {"duration": 2.5}
    with pytest.raises(SynthesisError, match="partial results of another run"):
        read_journal(path, {"task": "door", "module_set": "b"})
    assert read_journal(tmp_path / "none.jsonl", {}) == {}


def test_module_db_with_inventory_none_feasible(
    improv_db: Path, inventory: Path, tmp_path: Path, capsys
) -> None:
    counts = tmp_path / "counts.toml"
    text = inventory.read_text().replace(f'library = "{improv_db}"\n', "")
    counts.write_text(text.replace("PB23 = 1\n", ""))  # 2 joint modules: at most 4 DOF
    out = tmp_path / "o"
    code = main(["synthesize", "--task", str(TRAJ), "--task-config", str(TASK),
                 "--module-db", str(improv_db), "--inventory", str(counts),
                 "--out", str(out), "--closed-loop", "0", "--quiet"])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 3, text
    assert "no feasible assembly: the dof stage eliminated the last candidates" in text
    doc = json.loads((out / "synthesis.json").read_text())
    assert doc["best"] is None and doc["search"]["complete"] == 0
    assert doc["search"]["example_reasons"]["dof"].endswith("DOF < 5 required by the task")
    args = ["--module-db", str(improv_db), "--out", str(tmp_path / "p"), "--quiet"]
    code = main(["synthesize", "--task", str(TRAJ), "--task-config", str(TASK), *args])
    assert code == 2
    assert "goes with --inventory" in capsys.readouterr().err


def test_time_limit_stops_and_keeps_the_partial_results(
    inventory: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "o"
    code = main(["synthesize", "--task", str(TRAJ), "--task-config", str(TASK),
                 "--modules", str(inventory), "--out", str(out), "--closed-loop", "0",
                 "--quiet", "--workers", "1", "--time-limit", "1e-6"])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 3, text  # nothing evaluated yet: no best
    assert "stopped at the time limit" in text and "--resume" in text
    doc = json.loads((out / "synthesis.json").read_text())
    assert doc["complete"] is False and doc["best"] is None
    assert any("stopped at the time limit (1e-06 s)" in n for n in doc["notes"])
    assert Path(f"{out}.partial.jsonl").is_file()  # kept for --resume
    assert main(["synthesize", "--task", str(TRAJ), "--task-config", str(TASK),
                 "--modules", str(inventory), "--out", str(out), "--quiet",
                 "--time-limit", "0"]) == 2  # fmt: skip
