"""``flexauto demo`` end to end on the shipped scenes (the README's main command)."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexauto.assembly.robot_dir import load_robot
from flexauto.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out)]) == 0
    return out


def test_summary_and_report(demo_out: Path) -> None:
    summary = json.loads((demo_out / "summary.json").read_text())
    scenes = {s["scene"]: s for s in summary["scenes"]}
    assert set(scenes) == {"door", "pick_place"}
    for s in scenes.values():
        assert s["funnel"][:2] == [9_864_100, 83]
        assert all(a >= b for a, b in zip(s["funnel"][1:], s["funnel"][2:], strict=False))
        assert s["best"] is not None and s["task_time_s"] > 0
    report = (demo_out / "report.md").read_text()
    assert "9,864,100 -> 83" in report and scenes["door"]["best"] in report
    assert scenes["door"]["demonstrations"] == 3 and scenes["pick_place"]["demonstrations"] == 9
    assert '{"tracking"' not in report  # runs are a table, not run.json pasted
    for s in scenes.values():
        for name, run in s["runs"].items():
            rms = run["tracking"]["position_error_mm"]["rms"]
            assert f"| `{name}` | ok | {run['task_duration_s']:.2f} | {rms:.3f} /" in report
    for scene in scenes:
        for png in ("model.png", "traj.png", "run/tracking.png", "synthesis/funnel.png"):
            assert (demo_out / scene / png).stat().st_size > 10_000, png
            assert f"{scene}/{png}" in report


def test_door_run_presses_20_newton(demo_out: Path) -> None:
    run = json.loads((demo_out / "door" / "run" / "run.json").read_text())
    assert run["pressing"]["position_error_mm"]["rms"] <= 1.0
    assert run["pressing"]["position_error_mm"]["max"] <= 3.0
    assert run["contact_force"]["fraction_within"] >= 0.9
    assert not run["torque"]["above_limit"] and not run["fault"]
    assert run["failure"] == "" and run["touch"]["ticks"] == 0  # flexauto run's verdict: ok


def test_a_failed_run_is_described_as_failed() -> None:
    """The demo's line for a run says what ``flexauto run`` would say of it (a run whose arm
    was blocked printed its figures as if it had done the task)."""
    from flexauto.pipeline.chain import _describe, _run_summary

    why = "touch: m5_ball hits scene body post from t=8.908 s"
    metrics = {"tracking": {"position_error_mm": {"rms": 127.0, "max": 532.0},
                            "orientation_error_deg": {"rms": 9.0, "max": 20.0}},
               "fault": "", "failure": why}  # fmt: skip
    assert _describe(_run_summary(metrics)).startswith(f"run FAILED ({why}), tracking error")
    assert not _describe(_run_summary({**metrics, "failure": ""})).startswith("run FAILED")


def test_pick_place_new_combinations(demo_out: Path) -> None:
    """The never-demonstrated combinations are part of the synthesis, checked in advance, and
    run when the check passes; a combination the check rejects is not run.

    new_2's transit passes ~0.35 m from the base axis at 0.305 m height, on the inner edge of
    every lwa4p_paper arm's workspace with the gripper down: with its generating motion the
    best robot's branch self-collides (1.9 mm) and no robot of the set does the shipped frames,
    new_1 and new_2 together. Whether the check accepts new_2 on the synthesized robot then
    depends on millimetres of the learned transit (benchmarks/bench_pbd_transit.py prints its
    bow toward the base); plain EM passed it, the shrinkage estimator without frame context
    (bow 17 mm at step 96) did not, and forced, that run dropped the cube 65 mm off.
    """
    summary = json.loads((demo_out / "summary.json").read_text())
    pp = next(s for s in summary["scenes"] if s["scene"] == "pick_place")
    assert set(pp["checks"]) == {"new_1", "new_2"} and pp["checks"]["new_1"]
    assert any("new_1, new_2 together" in n for n in pp["notes"]), pp["notes"]
    for name in ("run", "new_1/run", "new_2/run"):
        if name != "run" and not pp["checks"][name.split("/")[0]]:
            assert not (demo_out / "pick_place" / name).exists(), name  # rejected: not run
            continue
        run = json.loads((demo_out / "pick_place" / name / "run.json").read_text())
        assert run["placement"]["position_error_mm"] <= 10.0, name
        assert run["placement"]["angle_error_deg"] <= 5.0, name
        assert not run["fault"] and not run["torque"]["above_limit"], name
        # a new combination runs as `flexauto run` runs it: on the law the stages rank for it
        # (it ran on the trajectory's own timing until session 6)
        assert run["time_law"]["source"] != "task", (name, run["time_law"])
        assert run["time_law"]["ranked_duration_s"] and run["time_law"]["from_ranked_start"]


def test_scenes_report_what_learn_reports(demo_out: Path) -> None:
    summary = json.loads((demo_out / "summary.json").read_text())
    report = (demo_out / "report.md").read_text()
    for s in summary["scenes"]:
        model = json.loads(str(np.load(demo_out / s["scene"] / "model.npz")["meta"]))
        assert len(model["report"]["heldout"]) == s["demonstrations"]  # learn's check, run
        assert "scores_mm" in model["report"]["selection"]  # held-out count selection
        held = [n for n in s["notes"] if n.startswith("each of ")]
        assert len(held) == 1 and held[0] in report
        assert [n for n in s["notes"] if n.startswith("warning: ")] == [
            f"warning: {n}" for n in model["notes"]
        ]


def test_best_robot_replays_its_log(demo_out: Path) -> None:
    """The chosen robot's MJCF, driven through the logged q, puts the tool where the log says:
    the pen tip as measured in the twin, and the tracked tcp (pen slide at its nominal
    compression) as the controller reports it."""
    best = demo_out / "door" / "synthesis" / "best"
    model = mujoco.MjModel.from_xml_path(str(best / "robot.xml"))
    assert (
        load_robot(best)[0].sequence == json.loads((best / "assembly.json").read_text())["sequence"]
    )
    log = np.load(demo_out / "door" / "run" / "log.npz")
    data = mujoco.MjData(model)
    tool = [i for i in range(model.nq) if i not in set(log["arm_index"].tolist())]
    assert tool == [model.nq - 1]  # the pen's slide
    for k in range(0, len(log["t"]), 500):
        data.qpos[:] = log["q"][k]
        mujoco.mj_kinematics(model, data)
        # the log holds encoder readings (0.001 deg ticks): ~2e-5 m per joint at 1 m reach
        assert np.allclose(data.site("tcp").xpos, log["tip_position"][k], atol=2e-4)
        data.qpos[tool] = log["q_tool_nominal"][tool]
        mujoco.mj_kinematics(model, data)
        assert np.allclose(data.site("tcp").xpos, log["tcp_position"][k], atol=1e-6)
