"""A task world nobody shipped (``tests/worlds.py``), through every stage: the stages agree.

The wipe world (a pen pressing a stroke across a tilted plate) is written through the public
file formats only; these tests learn, reproduce, synthesize, check and run it through the CLI
and compare what the stages say about one robot, and read variants of its files that the
shipped scenes never exercise (a scene MJCF under another name, a force at or below the
pen spring's preload).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
from worlds import make_wipe

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.robot_dir import load_robot
from flexauto.backends.collision import CollisionCheck
from flexauto.backends.scene import SceneSetup, build_world, find_scene
from flexauto.cli import main
from flexauto.control.run import RunOptions, run_task
from flexauto.control.time_law import ranked_time_law
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.closed_loop import ClosedLoopStage, closed_loop_stage
from flexauto.synthesis.task import SynthesisTask
from flexauto.task_toml import read_task_toml

pytestmark = pytest.mark.slow

ROBOT = "base,pb145,link350,pb115,link350,pb145,pen"  # the paper kit's best on this world
PLATE = (0.45, 0.1, 0.08, 20.0, 20.0)  # the world's plate and its demonstrated plates
DEMOS = ((0.43, 0.08, 0.07, 15.0, 15.0), (0.47, 0.13, 0.09, 25.0, 25.0),
         (0.46, 0.06, 0.08, 18.0, 10.0), (0.42, 0.12, 0.10, 23.0, 28.0))  # fmt: skip


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wipe world (pressing 10 N: the pen spring's preload) and its reproduced task."""
    root = tmp_path_factory.mktemp("wipe")
    scene = make_wipe(root / "wipe", plate=PLATE, demos=DEMOS)
    learn = ["learn", str(scene / "demos"), "--out", str(root / "model.npz"), "--components", "8"]
    assert main(learn) == 0
    assert main(["reproduce", str(root / "model.npz"), "--frames", str(scene / "frames.json"),
                 "--out", str(root / "traj.npz")]) == 0  # fmt: skip
    return scene


def _traj(world: Path) -> Path:
    return world.parent / "traj.npz"


def _moved_plate(folder: Path, dz: float) -> None:
    """Write ``folder/scene.xml`` with the plate ``dz`` higher than in the world's file."""
    text = (folder / "scene.xml").read_text()
    pos = text.split('<body name="plate" pos="')[1].split('"')[0]
    x, y, z = (float(v) for v in pos.split())
    (folder / "scene.xml").write_text(text.replace(pos, f"{x} {y} {z + dz}"))


def test_scene_mjcf_named_in_task_toml_is_the_run_world(world: Path, tmp_path: Path) -> None:
    """``scene.mjcf = "world.xml"``: synthesis, the closed-loop stage and the run read that
    file (the run looked for ``scene.xml`` only: 'unknown scene' without one, the other
    world beside a stale one; the closed-loop stage was skipped)."""
    folder = tmp_path / "renamed"
    shutil.copytree(world, folder, ignore=shutil.ignore_patterns("demos"))
    (folder / "scene.xml").rename(folder / "world.xml")
    toml = folder / "task.toml"
    toml.write_text(toml.read_text().replace('mjcf = "scene.xml"', 'mjcf = "world.xml"'))
    assert find_scene(folder) == folder
    setup = SceneSetup.load(folder)
    assert setup.xml == folder / "world.xml"
    task = SynthesisTask.from_files(_traj(world), toml)
    assert task.scene_xml == folder / "world.xml"
    assert isinstance(closed_loop_stage(task), ClosedLoopStage)
    # a stale scene.xml beside it (the plate 10 cm higher) is not read by anyone
    shutil.copy(folder / "world.xml", folder / "scene.xml")
    _moved_plate(folder, 0.1)
    robot = Assembly.from_string(ROBOT, ModuleLibrary.from_folder())
    model = build_world(robot, SceneSetup.load(folder), {})
    plate = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "plate")
    want = SceneSetup.load(world).raw["frames"]["plate"]["position"]
    assert np.allclose(model.body_pos[plate], want, atol=1e-9)


def test_scene_xml_without_mjcf_key_is_read_by_synthesis_too(world: Path, tmp_path: Path) -> None:
    """A ``task.toml`` without ``scene.mjcf`` beside a ``scene.xml``: the run reads the
    ``scene.xml``, and so does synthesis (it planned in an empty world)."""
    folder = tmp_path / "nokey"
    shutil.copytree(world, folder, ignore=shutil.ignore_patterns("demos"))
    toml = folder / "task.toml"
    toml.write_text(toml.read_text().replace('mjcf = "scene.xml"\n', ""))
    assert SceneSetup.load(folder).xml == folder / "scene.xml"
    assert SynthesisTask.from_files(_traj(world), toml).scene_xml == folder / "scene.xml"
    (folder / "scene.xml").unlink()  # neither: the robot alone for both
    assert SceneSetup.load(folder).xml is None
    assert SynthesisTask.from_files(_traj(world), toml).scene_xml is None


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def best(world: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper kit's best robot folder for the world (synthesized once)."""
    synth = tmp_path_factory.mktemp("synth") / "synth"
    assert main(["synthesize", "--task", str(_traj(world)), "--task-config",
                 str(world / "task.toml"), "--modules", "lwa4p_paper", "--out", str(synth),
                 "--workers", "1", "--quiet"]) == 0  # fmt: skip
    return synth / "best"


def test_chain_at_the_spring_preload(world: Path, best: Path, tmp_path: Path) -> None:
    """learn -> reproduce -> synthesize -> check -> run on the new world: the run presses the
    task's 10 N (the pen's preload: compression 0; the run planned no contact at all, no force
    feed-forward and no contact_force in run.json, while synthesis ranked the 10 N load), runs
    the ranked time and tracks as the closed-loop stage said."""
    traj, synth, out = _traj(world), best.parent, tmp_path / "run"
    best = _json(synth / "synthesis.json")
    ranked = best["ranking"][0]
    assert main(["check", "--robot", str(synth / "best"), "--task", str(traj),
                 "--task-config", str(world / "task.toml")]) == 0  # fmt: skip
    assert main(["run", "--robot", str(synth / "best"), "--task", str(traj), "--scene",
                 str(world), "--backend", "sim", "--out", str(out)]) == 0  # fmt: skip
    run = _json(out / "run.json")
    assert run["time_law"]["from_ranked_start"] and run["retime"]["factor"] == 1.0
    assert run["task_duration_s"] == pytest.approx(ranked["duration"], abs=1e-3)
    force = run["contact_force"]
    assert force["target_n"] == 10.0 and force["fraction_within"] > 0.9, force
    closed = best["closed_loop"][ranked["assembly"]]
    assert not closed["eliminated"]
    assert run["tracking"]["position_error_mm"]["rms"] == pytest.approx(
        closed["rms_position_error_mm"], rel=0.05
    )
    assert run["collision_ticks"] == 0


def test_force_below_the_spring_preload_is_one_verdict(world: Path, tmp_path: Path) -> None:
    """5 N with a pen whose spring gives 10..30 N: synthesis' kinematic+static stage, check and
    run give one verdict naming the spring (check said feasible; synthesis spent the stages
    up to the closed loop; run failed at its set-up)."""
    folder = tmp_path / "soft"
    shutil.copytree(world, folder, ignore=shutil.ignore_patterns("demos"))
    toml = folder / "task.toml"
    toml.write_text(
        toml.read_text().replace("wrench = [0.0, 0.0, 10.0,", "wrench = [0.0, 0.0, 5.0,")
    )
    traj, robot = _traj(world), tmp_path / "robot"
    why = "5 N needs -5.0 mm of compression; its spring gives 10..30 N"
    synth = tmp_path / "synth"
    code = main(["synthesize", "--task", str(traj), "--task-config", str(toml), "--modules",
                 "lwa4p_paper", "--out", str(synth), "--workers", "1", "--quiet"])  # fmt: skip
    assert code == 3
    out = _json(synth / "synthesis.json")
    expensive = {k: v for k, v in out["eliminated"].items() if v["stage"] == "kinematic+static"}
    assert expensive and all(why in v["reason"] for v in expensive.values()), expensive
    assert all(v["stage"] not in ("collision", "closed loop") for v in out["eliminated"].values())
    assert main(["assemble", "--modules", "lwa4p_paper", "--sequence", ROBOT,
                 "--out", str(robot)]) == 0  # fmt: skip
    assert main(["check", "--robot", str(robot), "--task", str(traj),
                 "--task-config", str(toml)]) == 3  # fmt: skip
    argv = ["run", "--robot", str(robot), "--task", str(traj), "--scene", str(folder),
            "--out", str(tmp_path / "run")]  # fmt: skip
    assert main(argv) == 3  # the stages eliminate it: not run
    assert main([*argv, "--timing", "task"]) == 2  # forced: refused, naming the task file


def _changed(world: Path, folder: Path, old: str, new: str, xml: str = "") -> Path:
    shutil.copytree(world, folder, ignore=shutil.ignore_patterns("demos"))
    toml = folder / "task.toml"
    assert old in toml.read_text()
    toml.write_text(toml.read_text().replace(old, new))
    if xml:
        scene = folder / "scene.xml"
        scene.write_text(scene.read_text().replace("  </worldbody>", xml + "  </worldbody>"))
    return folder


def test_the_best_on_another_scene_runs_what_the_stages_rank_there(
    world: Path, best: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same trajectory in a scene whose task.toml moves the base or adds an obstacle:
    run took the folder's ranked joint path anyway (it matched the trajectory only), so with
    the base 8 cm away and turned it tracked a reference 385 mm from the task and said 'run
    ok' while check said collision; with a post in the arm's way it ran into it (0 N, 491 mm)
    and said 'run ok'. Now the stages rank the robot in the scene first, as check does (since
    5494576 the kinematic stage keeps a branch the collision stage passes, so the turned base
    is feasible: the run follows the task there on the law ranked now)."""
    traj = str(_traj(world))
    geom = '<geom name="post" type="box" size="0.03 0.03 0.12"/>'
    post = f'    <body name="post" pos="0.25 0.05 0.25">\n      {geom}\n    </body>\n'
    blocked = _changed(world, tmp_path / "post", '"plate_post"]', '"plate_post", "post"]', post)
    turned = _changed(world, tmp_path / "turned", "base_position = [0.0, 0.0, 0.0]\n"
                      "base_quaternion = [1.0, 0.0, 0.0, 0.0]",
                      "base_position = [0.05, -0.08, 0.03]\n"
                      "base_quaternion = [0.819152, 0.0, 0.0, 0.573576]")  # fmt: skip
    check = ["check", "--robot", str(best), "--task", traj,
             "--task-config", str(blocked / "task.toml")]  # fmt: skip
    assert main(check) == 3
    verdict = capsys.readouterr().out.splitlines()[-1].split("collision: ")[1]
    run = ["run", "--robot", str(best), "--task", traj, "--scene", str(blocked),
           "--out", str(tmp_path / "run")]  # fmt: skip
    assert main(run) == 3
    out = capsys.readouterr().out
    assert "not run: the collision stage eliminates" in out and verdict in out, out
    # the ranked law run in the blocked scene anyway (run_task, as the CLI ran it before
    # 61c7aa2): the arm pushes on the post, touching it under the 1 mm tolerance: not ok, by
    # what the pushing does (a torque held at its limit), the touch named beside it
    with np.load(traj) as z:
        law, _ = ranked_time_law(best, z["t"], z["position"])
    assert law is not None
    pushed = run_task(load_robot(best)[0], traj, blocked, RunOptions(time_law=law))
    assert not pushed.ok, pushed.metrics["tracking"]
    touch = pushed.metrics["touch"]
    assert pushed.failure.startswith("torque saturated: "), pushed.failure
    assert pushed.failure.endswith(f"; touching: {touch['text']}"), pushed.failure
    assert pushed.metrics["collision_ticks"] == 0 and 0.0 < touch["deepest_mm"] < 1.0, touch
    # the base 1 cm away, or 8 cm away and turned: feasible there (check: exit 0); the run
    # follows the task, on the law ranked now
    moved = _changed(world, tmp_path / "moved", "base_position = [0.0, 0.0, 0.0]",
                     "base_position = [0.01, 0.0, 0.0]")  # fmt: skip
    for scene in (moved, turned):
        check = ["check", "--robot", str(best), "--task", traj,
                 "--task-config", str(scene / "task.toml")]  # fmt: skip
        assert main(check) == 0, capsys.readouterr().out
        out = tmp_path / f"{scene.name}_run"
        assert main(["run", "--robot", str(best), "--task", traj, "--scene", str(scene),
                     "--out", str(out)]) == 0  # fmt: skip
        assert "was ranked for another scene or base" in capsys.readouterr().out
        with np.load(out / "log.npz") as log, np.load(_traj(world)) as task:
            ref = log["ref_position"][log["phase"] == 2]
            gap = np.linalg.norm(ref[:, None, :] - task["position"][None], axis=2).min(axis=1)
        assert np.median(gap) < 0.005, (scene.name, np.median(gap))  # pressing offset, grid


def test_the_transfer_world_reads_as_a_gripper_task(tmp_path: Path) -> None:
    """The generator's gripper world (tests/worlds.py make_transfer): its files are what
    every command reads (task.toml with events on its frames, demonstrations with a grip
    column, the scene's frames on bodies). By hand it ran learn -> synthesize -> check -> run:
    ranked 6.2947 s, run 6.294 s, 0.147 mm RMS on both, placed 2.47 mm (2026-12-15)."""
    from worlds import make_transfer

    from flexauto.demos.demoset import DemoSet

    folder = make_transfer(tmp_path / "tr", pick=(0.42, -0.12, 0.08, 10.0),
                           place=(0.40, 0.16, 0.16, -15.0))  # fmt: skip
    demos = DemoSet.from_folder(folder / "demos")
    assert len(demos) == 4 and demos.frame_names == ("pick", "place")
    assert demos.extra_names == ("grip",)
    setup = SceneSetup.load(folder)
    assert setup.tool == "gripper" and setup.object_name == "object"
    robot = Assembly.from_string("base,pb145,link350,pb115,link350,pb145,gripper",
                                 ModuleLibrary.from_folder())  # fmt: skip
    model = build_world(robot, setup, setup.frames)
    obj = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert np.allclose(model.body_pos[obj][:2], setup.frames["pick"].translation[:2], atol=1e-9)


def test_a_scene_folder_task_names_its_folder(world: Path, monkeypatch) -> None:
    """synthesize --scene FOLDER: the task's source named 'scenes//abs/folder'."""
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    task = SynthesisTask.from_scene(str(world))
    assert task.source.startswith(f"{world} (reproduced from 4 demonstrations"), task.source


def test_a_pressing_run_that_reaches_no_surface_says_so(
    world: Path, best: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--frames moving the plate 0.5 m up: the pen presses nothing and the run printed no
    pressing line at all (run.json had no contact_force), as if the task did not press."""
    from flexauto.demos.io import frames_to_json
    from flexauto.geometry import SE3

    plate = SceneSetup.load(world).frames["plate"]
    frames = tmp_path / "away.json"
    up = SE3(plate.rotation, plate.translation + np.array([0.0, 0.0, 0.5]))
    frames.write_text(frames_to_json({"plate": up}))
    out = tmp_path / "run"
    assert main(["run", "--robot", str(best), "--task", str(_traj(world)), "--scene", str(world),
                 "--frames", str(frames), "--out", str(out)]) == 0  # fmt: skip
    assert "pressing: none: the task presses 10 N, but its path never reaches a surface" in (
        capsys.readouterr().out
    )
    press = json.loads((out / "run.json").read_text())["press"]
    assert press["touches"] is False and press["target_n"] == 10.0


def test_object_mass_is_the_mass_the_twin_simulates(tmp_path: Path) -> None:
    """task.object_mass was read by nothing: 2 kg in task.toml with a 0.1 kg cube in the
    scene passed every command (the twin simulated 0.1 kg). Now every reader refuses it."""
    from worlds import make_transfer

    from flexauto.errors import BackendError, SynthesisError

    folder = make_transfer(tmp_path / "tr", mass=0.1)
    SceneSetup.load(folder)  # as written: they agree
    toml = folder / "task.toml"
    toml.write_text(toml.read_text().replace("object_mass = 0.1", "object_mass = 2.0"))
    with pytest.raises(BackendError, match=r"object_mass = 2 kg, but scene.xml gives the object"):
        SceneSetup.load(folder)
    t = np.linspace(0.0, 1.0, 5)
    arrays = (t, np.tile([0.4, 0.0, 0.3], (5, 1)), np.tile([0.0, 1.0, 0.0, 0.0], (5, 1)))
    config = read_task_toml(toml)
    with pytest.raises(SynthesisError, match=r"'object' 0.1 kg \(the mass the twin simulates\)"):
        SynthesisTask.from_arrays(*arrays, config, grip=np.zeros(5), root=folder)


@pytest.fixture(scope="module")
def paper_robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The world's robot assembled from the paper kit (no ranked law in its folder)."""
    folder = tmp_path_factory.mktemp("paper") / "robot"
    assert main(["assemble", "--modules", "lwa4p_paper", "--sequence", ROBOT,
                 "--out", str(folder)]) == 0  # fmt: skip
    return folder


def test_an_arm_blocked_by_a_scene_body_is_a_failed_run(
    world: Path, paper_robot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A box in the arm's way, run on the task's own timing: the forearm pushes on it for
    seconds, every torque at its limit, 127 mm RMS off the task, pressing nothing; MuJoCo's
    soft contact held it 0.48 mm deep, below the rule set's 1 mm, so no collision counted and
    the run said 'run ok' (exit 0). Now exit 3: its torques held at their limits, saying
    what touched what, when, how deep."""
    blocked = make_wipe(tmp_path / "blocked", plate=PLATE, demos=DEMOS,
                        obstacle=(0.40, 0.10, 0.30, 0.03))  # fmt: skip
    out = tmp_path / "run"
    argv = ["run", "--robot", str(paper_robot), "--task", str(_traj(world)), "--scene",
            str(blocked), "--timing", "task", "--out", str(out)]  # fmt: skip
    assert main(argv) == 3
    text = capsys.readouterr().out
    run = _json(out / "run.json")
    touch = run["touch"]
    assert run["collision_ticks"] == 0 and touch["deepest_mm"] < 1.0, touch  # the old verdict
    assert touch["first"] == "m5_ball hits scene body post", touch
    held = run["torque"]["held_at_limit"]
    assert held["longest_s"] > 1.0, held  # what the pushing does: the torques clip
    assert run["failure"].startswith(f"torque saturated: {held['joint']} at its limit"), run
    line = f"run FAILED ({run['failure']})"
    assert line in text and line.endswith(f"; touching: {touch['text']})"), text
    assert f"from t={touch['from_s']:.3f} s" in line
    assert f"{touch['deepest_mm']:.2f} mm deep" in line
    # what the blocked arm also shows: off the task
    assert run["tracking"]["position_error_mm"]["rms"] > 50.0
    with np.load(out / "log.npz") as log:
        assert log["robot_contacts"].any() and log["touch_depth"].max() * 1e3 == pytest.approx(
            touch["deepest_mm"]
        )


def test_the_pen_pressing_the_plate_is_no_touch(
    world: Path, paper_robot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same run without the box: the pen's tip presses the plate (a contact of a pair the
    rules count, within the spring's travel) and the run is ok."""
    out = tmp_path / "run"
    argv = ["run", "--robot", str(paper_robot), "--task", str(_traj(world)), "--scene",
            str(world), "--timing", "task", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert "run ok" in capsys.readouterr().out
    run = _json(out / "run.json")
    assert run["failure"] == "" and run["touch"]["ticks"] == 0
    assert run["contact_force"]["fraction_within"] > 0.9, run["contact_force"]
    with np.load(out / "log.npz") as log:
        pressed = log["force"] > 5.0
        assert pressed.sum() > 500 and not log["touch_depth"].any()


def _beside_the_path(best: Path, world: Path, root: Path, overlap: float) -> tuple[float, ...]:
    """A 6 cm box (centre, half size) beside ``best``'s ranked run in ``world``: moved along
    y from the forearm's way until the run's configurations (without the box) overlap it
    ``overlap`` deep at most [m], the touch ``check`` allows (bisected; the run's own path,
    so the box follows whatever the stages rank)."""
    far = make_wipe(root / "far", plate=PLATE, demos=DEMOS, obstacle=(0.40, 0.10, 2.0, 0.03))
    traj = _traj(world)
    with np.load(traj) as z:
        law, _ = ranked_time_law(best, z["t"], z["position"])
    robot = load_robot(best)[0]
    free = run_task(robot, traj, far, RunOptions(time_law=law))
    assert free.ok and free.metrics["touch"]["ticks"] == 0, free.failure
    rules = CollisionCheck(free.world, robot, ["plate", "plate_post", "post"])
    post = mujoco.mj_name2id(free.world, mujoco.mjtObj.mjOBJ_BODY, "post")
    qs = free.log["q"][::2]  # (T/2, nq) every 4 ms

    def deepest(y: float) -> float:
        free.world.body_pos[post] = (0.40, y, 0.30)
        return max(rules.deepest(q)[0] for q in qs)

    lo, hi = 0.10, 0.40  # y [m]: in the forearm's way / clear of it
    assert deepest(lo) > 1e-3 and deepest(hi) == 0.0
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if deepest(mid) > overlap else (lo, mid)
    assert 0.5 * overlap < deepest(hi) <= overlap
    return (0.40, hi, 0.30, 0.03)


def test_a_graze_check_allows_is_no_failed_run(
    world: Path, best: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A box beside the best's path so that it passes 0.4 mm inside it: check passes it (a
    touch, within the rule set's 1 mm), synthesis' closed-loop stage ranks it and the run
    grazes the box for a tenth of a second, tracking as without it. The run failed it
    ('touch: m4_link hits scene body post ..., 0.10 s in contact, up to 0.08 mm deep', exit
    3) and so did the closed-loop stage: one depth rule now, for planned and measured
    configurations."""
    box = _beside_the_path(best, world, tmp_path, 0.4e-3)
    graze = make_wipe(tmp_path / "graze", plate=PLATE, demos=DEMOS, obstacle=box)
    traj = str(_traj(world))
    assert main(["check", "--robot", str(best), "--task", traj,
                 "--task-config", str(graze / "task.toml")]) == 0  # fmt: skip
    out = tmp_path / "run"
    assert main(["run", "--robot", str(best), "--task", traj, "--scene", str(graze),
                 "--out", str(out)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    run = _json(out / "run.json")
    touch = run["touch"]
    assert touch["ticks"] > 0 and touch["first"] == "m4_link hits scene body post", touch
    assert 0.0 < touch["deepest_mm"] < 1.0 and run["collision_ticks"] == 0, touch
    assert run["failure"] == "" and "run ok" in text
    said = f"touch: {touch['text']} (touching: under the rule set's 1 mm, no collision)"
    assert said in text, text
    synth = tmp_path / "synth"
    assert main(["synthesize", "--task", traj, "--task-config", str(graze / "task.toml"),
                 "--modules", "lwa4p_paper", "--out", str(synth), "--workers", "1",
                 "--quiet"]) == 0  # fmt: skip
    ranked = _json(synth / "synthesis.json")
    assert ranked["best"] == ROBOT and not ranked["closed_loop"][ROBOT]["eliminated"], ranked


def test_three_independent_frames_generalize_to_new_pads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A task through three frames nobody shipped (tests/worlds.py make_relay: the pen over
    pad a, via pad b, to pad c, each pad shifted and turned on its own): learned from 6
    demonstrations through the CLI, reproduced for 4 new pad layouts from the same
    distribution, start, via and end stay within 5 mm of their pad-fixed targets (measured
    over 8 layouts: worst 0.9 / 4.9 / 2.5 mm; 12 demonstrations: 0.9 / 1.1 / 1.4 mm); the
    demonstrations' pads never rose or tilted, and learn says so for each pair."""
    from worlds import make_relay, relay_frames, relay_motion

    from flexauto.pbd.model import TaskModel

    folder = make_relay(tmp_path / "relay", n_demos=6)
    model = tmp_path / "model.npz"
    argv = ["learn", str(folder / "demos"), "--out", str(model), "--components", "8",
            "--no-validate"]  # fmt: skip
    assert main(argv) == 0
    said = capsys.readouterr().out
    for pair in ("frame b moved relative to frame a", "frame c moved relative to frame a",
                 "frame c moved relative to frame b"):  # fmt: skip
        assert f"warning: {pair} in only 3 of 6 directions (2 of 3 shifts, 1 of 3 turns)" in said
    learned = TaskModel.load(model)
    rng = np.random.default_rng(99)
    for _ in range(4):
        frames = relay_frames(rng)
        got = learned.reproduce(frames, samples=200).position
        want = relay_motion(frames)(np.linspace(0.0, 1.0, 200))["position"]
        start, end = (np.linalg.norm(got[k] - want[k]) for k in (0, -1))
        via = np.linalg.norm(got - want[100], axis=1).min()
        assert max(start, via, end) < 5e-3, (start, via, end)


def test_three_frame_demonstrations_in_millimetres_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same world written as a capture system in millimetres writes it (make_relay
    scale=1000): one stderr line naming the file and the unit, exit 2."""
    from worlds import make_relay

    folder = make_relay(tmp_path / "mm", n_demos=3, scale=1000.0)
    assert main(["learn", str(folder / "demos"), "--out", str(tmp_path / "m.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "relay_1.csv" in err and "(millimetres?)" in err, err
