"""``flexauto validate``: random new contexts, each reproduced, checked and run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from flexauto.backends import SceneSetup
from flexauto.cli import main
from flexauto.pipeline.validate import sample_contexts


def test_contexts_stay_in_the_demonstrated_region() -> None:
    setup = SceneSetup.load("pick_place")
    assert setup.folder is not None
    demos = [
        json.loads(p.read_text())["frames"] for p in (setup.folder / "demos").glob("*.frames.json")
    ]
    for frames in sample_contexts(setup, 20, seed=3):
        for name in ("pick", "place"):
            seen = np.array([d[name]["position"] for d in demos])
            p = frames[name].translation
            assert np.all(p[:2] >= seen[:, :2].min(0) - 1e-12)
            assert np.all(p[:2] <= seen[:, :2].max(0) + 1e-12)
    door_setup = SceneSetup.load("door")
    assert door_setup.folder is not None
    seen = np.array([json.loads(p.read_text())["frames"]["door"]["position"]
                     for p in (door_setup.folder / "demos").glob("*.frames.json")])  # fmt: skip
    door = sample_contexts(door_setup, 5, seed=1)
    lo, hi = seen.min(0) - 0.02, seen.max(0) + 0.02
    assert all(np.all((f["door"].translation >= lo) & (f["door"].translation <= hi)) for f in door)
    assert len({tuple(f["door"].translation) for f in door}) == 5


def test_contexts_keep_the_tilt_of_a_tilted_frame(tmp_path: Path) -> None:
    """A frame that is not a pad on a shelf (the wipe world's plate, tilted 30-40 deg in its
    demonstrations): every context had the plate flat (rot_z(yaw) only), outside the
    demonstrated region, and validate failed contexts the robot reaches (0 of 4 on a
    generated world whose production plate its synthesized best ran). The tilt is the
    production frame's; yaw and position as before."""
    from worlds import DEMO_PLATES, make_wipe

    folder = make_wipe(tmp_path / "wipe")
    setup = SceneSetup.load(folder)
    shipped = setup.frames["plate"]
    tilts = [t for _, _, _, t, _ in DEMO_PLATES]

    def tilt(R: np.ndarray) -> float:
        return float(np.degrees(np.arccos(np.clip(R[2, 2], -1.0, 1.0))))

    for frames in sample_contexts(setup, 10, seed=2):
        R = frames["plate"].rotation
        assert min(tilts) <= tilt(R) <= max(tilts), tilt(R)
        assert tilt(R) == pytest.approx(tilt(shipped.rotation), abs=1e-9)
    # pads (yaw only) are unchanged: still pure turns about the vertical
    for frames in sample_contexts(SceneSetup.load("pick_place"), 5, seed=3):
        assert all(abs(f.rotation[2, 2] - 1.0) < 1e-12 for f in frames.values())


@pytest.mark.slow
def test_validate_door_contexts(tmp_path: Path, capsys) -> None:
    code = main(["validate", "--scene", "door", "--contexts", "2", "--workers", "2",
                 "--out", str(tmp_path)])  # fmt: skip
    assert code == 0
    doc = json.loads((tmp_path / "validation.json").read_text())
    assert doc["contexts"] == 2 and doc["successes"] >= 1
    for r in doc["results"]:  # each context runs as `flexauto run` would: the ranked law
        assert r["timing"] == ("ranked" if r["feasible"] else "task"), r
        assert r["success"] == (r["feasible"] and r["twin_ok"]), r
        fine = r["metrics"]["pressing_rms_mm"] <= 1.0 and r["metrics"]["force_within"] >= 0.9
        assert fine or not r["twin_ok"], r  # the twin is ok only within the bar
        if r["success"]:
            assert fine and r["reason"] == "", r
    assert doc["check_agrees"] == sum(r["feasible"] == r["twin_ok"] for r in doc["results"])
    out = capsys.readouterr().out
    assert f"{doc['successes']}/2 contexts succeeded" in out
    assert f"check and twin agree on {doc['check_agrees']}/2 contexts" in out
    assert "  model: each of 3 demonstrations left out and reproduced: worst start/end" in out
    assert doc["notes"] and all(f"  model: {n}" in out for n in doc["notes"])


def test_validate_rejects_bad_arguments(tmp_path: Path, capsys) -> None:
    assert main(["validate", "--scene", "door", "--contexts", "0", "--out", str(tmp_path)]) == 2
    assert main(["validate", "--scene", "nowhere", "--out", str(tmp_path)]) == 2


@pytest.mark.slow
def test_validate_pick_and_place_contexts(tmp_path: Path) -> None:
    """Both contexts are placed within 10 mm / 5 deg, and a context could only fail where the
    check rejected it in advance (its reason names the pose).

    Context 0 (pick 0.376/-0.169, place 0.324/0.192) passes ~0.35 m from the base axis in
    transit, the inner edge of the paper arm's workspace with the gripper down: its generating
    motion misses by 0.4 mm there, so its run depends on millimetres of the learned transit
    (plain EM bowed 15 mm toward the base and the run coped; the shrinkage estimator without
    frame context bowed 24 mm and dropped the cube; the default, conditioned on the frames,
    places it within 0.4 mm).

    Context 1 strays 24.5 mm in transit where its path bar (10 mm + 3 sigma of the task
    model's tube) is 21.8 mm: it fails off the path, and check refuses it (a pose 3.6 mm from
    reach); until the path bar (2026-12-15) it said ok.
    """
    code = main(["validate", "--scene", "pick_place", "--contexts", "2", "--workers", "2",
                 "--seed", "5", "--out", str(tmp_path)])  # fmt: skip
    assert code == 0
    doc = json.loads((tmp_path / "validation.json").read_text())
    assert doc["successes"] == 1 and any("2σ tube" in n for n in doc["notes"])
    one = doc["results"][1]
    assert one["reason"].startswith("check: pose at t=") and not one["feasible"], one
    # `run` would refuse it; the twin at the trajectory's own timing fails it too
    assert (
        "; the twin at the task's own timing: off the path: the tcp strayed 24.5 mm"
        in (one["reason"])
    )
    assert one["timing"] == "task" and not one["twin_ok"]
    assert doc["check_agrees"] == 2 and doc["check_passes_twin_fails"] == 0
    for r in doc["results"]:
        if r["success"]:
            assert r["metrics"]["placement_mm"] <= 10.0 and r["metrics"]["placement_deg"] <= 5.0
            assert r["timing"] == "ranked" and r["feasible"] and r["twin_ok"]
        else:  # never a failure the check accepted
            assert not r["feasible"] and "check: pose at t=" in r["reason"], r


def test_unknown_executor_is_refused_before_any_work() -> None:
    from flexauto.errors import ControlError
    from flexauto.pipeline.validate import validate_scene

    with pytest.raises(ControlError, match=r"--executor 'dask': choose local or ray"):
        validate_scene("door", 1, executor="dask")


@pytest.mark.parametrize("robot", ["paper", "improv"])
def test_a_context_the_robot_cannot_start_is_a_failed_context(robot: str, tmp_path: Path) -> None:
    """A context whose first pose no start-up IK reaches ended the whole validation with an
    exit-2 error (found on a generated wipe world: 1 of 3 contexts); it is one failure. The
    context's robot is rebuilt from its own module library (validate --robot with an IMPROV
    robot folder: 'unknown module 1' in the shipped fragments)."""
    from flexauto.assembly.robot_dir import load_robot
    from flexauto.pipeline.validate import DEFAULT_ROBOTS, _frames_doc, _run_context
    from flexauto.synthesis.task import scenes_dir

    sequence, library = DEFAULT_ROBOTS["pen"], None
    if robot == "improv":
        sequence = "1,21,4,22,5,23,12,pen"
        out = tmp_path / "robot"
        assert main(["assemble", "--modules", "improv_kit", "--sequence", sequence,
                     "--out", str(out)]) == 0  # fmt: skip
        modules = load_robot(out)[1]
        library = (str(modules.root), bool(modules.repairs))

    fixture = Path(__file__).parent / "fixtures" / "control" / "door_traj.npz"
    with np.load(fixture) as z:
        traj = {k: z[k] for k in z.files}
    traj["position"] = traj["position"] + np.array([1.5, 0.0, 0.0])  # beyond the arm's reach
    folder = scenes_dir() / "door"
    job = {"index": 0, "frames": _frames_doc(SceneSetup.load(folder).frames), "traj": traj,
           "sequence": sequence, "scene_folder": str(folder), "library": library}  # fmt: skip
    result = _run_context(job)
    assert not result.success and not result.feasible and result.metrics == {}
    assert result.reason.startswith("run: the start-up IK found no solution"), result.reason
    assert "; check: " in result.reason


@pytest.mark.parametrize("scene", ["door", "pick_place"])
def test_contexts_of_frames_turned_about_the_vertical_are_exact_turns(scene: str) -> None:
    """A production frame with no tilt gives contexts turned about z alone, as exact turns
    (``cos`` on both diagonal entries, ``∓sin`` off it): pick-and-place's pads were turned
    by ``rot_z(yaw) @ tilt`` with a tilt of I to 1 ulp, so their rotations, and validate's
    figures, moved in the last digit after 5bebfd7."""
    for frames in sample_contexts(SceneSetup.load(scene), 8, seed=0):
        for frame in frames.values():
            R = frame.rotation
            assert R[1, 1] == R[0, 0] and R[0, 1] == -R[1, 0] and R[2, 2] == 1.0, R
