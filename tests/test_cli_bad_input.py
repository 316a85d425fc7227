"""Every command on corrupted inputs: exit 2, one stderr line, ``--out`` as it was.

One case per item of issue 12 (undecodable files, deep nesting, truncated or malformed
``.npz``, bad ``--out``, NaN/zero-quaternion/backwards trajectories, unknown ``task.toml``
keys, bounds on samples, durations, workers, contexts and module counts, mesh paths that
climb out of their database).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from flexauto.cli import main
from flexauto.demos.demoset import DemoSet
from flexauto.paths import data_dir
from flexauto.pbd.model import TaskModel

SCENES = data_dir("scenes")
MODULES = data_dir("modules_xml")
TRAJ = Path(__file__).parent / "fixtures" / "control" / "door_traj.npz"
PAPER = "base,pb145,link350,pb145,link350,pb115,pen"
DEEP = "[" * 100_000 + "]" * 100_000


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden staging folders included) and its content."""
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else b"<dir>"
            for p in sorted(folder.rglob("*"))}  # fmt: skip


def refused(argv: list[str], watch: Path, capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``flexauto ARGV``: exit 2, one stderr line naming the command, ``watch`` unchanged."""
    before = snapshot(watch)
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith(f"flexauto {argv[0]}: error: "), err
    assert snapshot(watch) == before, "the command changed its output folder"
    return lines[0]


def _arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "model.npz"
    TaskModel.fit(DemoSet.from_folder(SCENES / "door" / "demos"), components=3).save(path)
    return path


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("robot") / "robot"
    assert (
        main(["assemble", "--modules", "lwa4p_paper", "--sequence", PAPER, "--out", str(out)]) == 0
    )
    return out


@pytest.fixture
def ws(tmp_path: Path) -> Path:
    """A workspace whose ``out/`` holds a previous result that must survive a failure."""
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "previous.txt").write_text("a result of an earlier run\n")
    (tmp_path / "a_file").write_text("not a folder\n")
    return tmp_path


def _traj(ws: Path, edit: Callable[[dict[str, np.ndarray]], None]) -> Path:
    arrays = _arrays(TRAJ)
    edit(arrays)
    path = ws / "traj.npz"
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return path


def _truncated(ws: Path, src: Path) -> Path:
    path = ws / src.name
    data = src.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    return path


def _random_bytes(path: Path) -> Path:
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    return path


# --- learn -----------------------------------------------------------------------------------


def _demos(ws: Path) -> Path:
    demos = ws / "demos"
    shutil.copytree(SCENES / "door" / "demos", demos)
    return demos


def test_learn_undecodable_csv(ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = _demos(ws)
    bad = _random_bytes(sorted(demos.glob("*.csv"))[0])
    line = refused(
        ["learn", str(demos), "--out", str(ws / "out" / "model.npz")], ws / "out", capsys
    )
    assert str(bad) in line and "not UTF-8" in line


@pytest.mark.parametrize("scale", ["cell", "all"])
def test_learn_1e300_is_refused_before_anything_is_written(
    ws: Path, scale: str, capsys: pytest.CaptureFixture[str]
) -> None:
    demos = _demos(ws)
    csv = sorted(demos.glob("*.csv"))[0]
    rows = csv.read_text().splitlines()
    if scale == "cell":
        cells = rows[5].split(",")
        cells[1] = "1e300"
        rows[5] = ",".join(cells)
    else:  # the whole demonstration scaled by 1e300 (the half-written model.npz)
        scaled = []
        for r in rows[1:]:
            cells = r.split(",")
            cells[1:4] = [f"{float(c) * 1e300:g}" for c in cells[1:4]]
            scaled.append(",".join(cells))
        rows = [rows[0], *scaled]
    csv.write_text("\n".join(rows) + "\n")
    line = refused(
        ["learn", str(demos), "--out", str(ws / "out" / "model.npz")], ws / "out", capsys
    )
    assert str(csv) in line and "column 'x'" in line and "out of range" in line
    assert "accepted finite numbers with |value| <= 1e+06" in line


@pytest.mark.parametrize("where", ["a_file/model.npz", "/proc/x/model.npz"])
def test_learn_out_not_writable(ws: Path, where: str, capsys: pytest.CaptureFixture[str]) -> None:
    out = where if where.startswith("/") else str(ws / where)
    line = refused(["learn", str(SCENES / "door" / "demos"), "--out", out], ws, capsys)
    assert "--out" in line


@pytest.mark.parametrize("rrd", ["/proc/x.rrd", "a_file/x.rrd"])
def test_learn_rerun_not_writable_is_refused_first(
    ws: Path, rrd: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--rerun /proc/x.rrd`` was an internal error (exit 1) after model.npz had been moved
    into place: os.access says root may write in /proc, and only the move found out."""
    rrd = rrd if rrd.startswith("/") else str(ws / rrd)
    argv = ["learn", str(SCENES / "door" / "demos"), "--out", str(ws / "out" / "model.npz")]
    line = refused([*argv, "--rerun", rrd], ws, capsys)
    assert line.startswith(f"flexauto learn: error: --rerun {rrd}: "), line
    assert not (ws / "out" / "model.npz").exists()


# --- reproduce -------------------------------------------------------------------------------


def _model(ws: Path, model_file: Path, edit: Callable[[dict[str, np.ndarray]], None]) -> Path:
    arrays = _arrays(model_file)
    edit(arrays)
    path = ws / "model.npz"
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return path


def _set_meta(key: str, value: object) -> Callable[[dict[str, np.ndarray]], None]:
    def edit(a: dict[str, np.ndarray]) -> None:
        meta = json.loads(str(a["meta"]))
        meta[key] = value
        a["meta"] = np.array(json.dumps(meta))

    return edit


def _nan_cov(a: dict[str, np.ndarray]) -> None:
    a["covariances"] = np.full_like(a["covariances"], np.nan)


MODEL_EDITS: dict[str, Callable[[dict[str, np.ndarray]], None]] = {
    "means[..., :3]": lambda a: a.update(means=a["means"][..., :3]),
    "priors[:2]": lambda a: a.update(priors=a["priors"][:2]),
    "frame_names = 5": _set_meta("frame_names", 5),
    "nan covariances": _nan_cov,
    "text priors": lambda a: a.update(priors=np.array(["a", "b", "c"])),
}


@pytest.mark.parametrize("name", list(MODEL_EDITS))
def test_reproduce_malformed_model(
    ws: Path, model_file: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    model = _model(ws, model_file, MODEL_EDITS[name])
    argv = ["reproduce", str(model), "--frames", str(SCENES / "door" / "frames.json"),
            "--out", str(ws / "out" / "traj.npz")]  # fmt: skip
    assert str(model) in refused(argv, ws / "out", capsys)


def test_reproduce_truncated_model(
    ws: Path, model_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = _truncated(ws, model_file)
    argv = ["reproduce", str(model), "--frames", str(SCENES / "door" / "frames.json"),
            "--out", str(ws / "out" / "traj.npz")]  # fmt: skip
    line = refused(argv, ws / "out", capsys)
    assert str(model) in line and "BadZipFile" in line


@pytest.mark.parametrize(
    ("option", "value", "accepted"),
    [("--samples", "1000000000", "2..100000"), ("--samples", "1", "2..100000"),
     ("--duration", "inf", "(0, 100000]"), ("--duration", "0", "(0, 100000]"),
     ("--duration", "nan", "(0, 100000]")],
)  # fmt: skip
def test_reproduce_bounds(
    ws: Path, model_file: Path, option: str, value: str, accepted: str,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    argv = ["reproduce", str(model_file), "--frames", str(SCENES / "door" / "frames.json"),
            "--out", str(ws / "out" / "traj.npz"), option, value]  # fmt: skip
    assert accepted in refused(argv, ws / "out", capsys)


@pytest.mark.parametrize("content", [DEEP, '{"frames": {"hood": {"position": [0, 0, 0], '
                                     '"quaternion": [1, 0, 0, 0]}}}'])  # fmt: skip
def test_reproduce_bad_frames_name_the_file(
    ws: Path, model_file: Path, content: str, capsys: pytest.CaptureFixture[str]
) -> None:
    frames = ws / "frames.json"
    frames.write_text(content)
    argv = ["reproduce", str(model_file), "--frames", str(frames),
            "--out", str(ws / "out" / "traj.npz")]  # fmt: skip
    assert str(frames) in refused(argv, ws / "out", capsys)


def test_reproduce_frames_in_millimetres(
    ws: Path, model_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The door frame given in mm was reproduced 634 m away (exit 0), where learn refuses
    demonstrations in mm."""
    frames = ws / "frames.json"
    frames.write_text(
        '{"frames": {"door": {"position": [530, 0, 350], "quaternion": [1, 0, 0, 0]}}}'
    )
    argv = ["reproduce", str(model_file), "--frames", str(frames),
            "--out", str(ws / "out" / "traj.npz")]  # fmt: skip
    line = refused(argv, ws / "out", capsys)
    assert (
        f"{frames}: frame 'door' at [530.0, 0.0, 350.0] is 634.5 m from every demonstrated "
        "pose of it (nearest [0.545, 0.03, 0.34]); positions are in metres and must lie within "
        "10 m of one (millimetres?)" in line
    ), line


def test_run_frames_in_millimetres(
    ws: Path, robot: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """'run --scene door --frames mm.json' moved the door 634 m away and said 'run ok'."""
    frames = ws / "frames.json"
    frames.write_text(
        '{"frames": {"door": {"position": [530, 0, 350], "quaternion": [1, 0, 0, 0]}}}'
    )
    argv = ["run", "--robot", str(robot), "--task", str(TRAJ), "--scene", "door", "--frames",
            str(frames), "--out", str(ws / "out")]  # fmt: skip
    line = refused(argv, ws / "out", capsys)
    assert f"--frames {frames}: frame 'door' at [530.0, 0.0, 350.0] is 634.5 m from where " in line
    assert "must lie within 10 m of it (millimetres?)" in line, line


# --- assemble / assemblies -------------------------------------------------------------------


def _timor(ws: Path, improv_db: Path) -> Path:
    db = ws / "db" / "modules.json"
    db.parent.mkdir()
    shutil.copytree(improv_db.parent / "STLfiles", db.parent / "STLfiles")
    db.write_text(improv_db.read_text())
    return db


IMPROV = "1,21,14,22,6,23,15,101"


@pytest.mark.parametrize("kind", ["bytes", "deep", "climbs_out", "symlink_out"])
def test_assemble_bad_timor_database(
    ws: Path, improv_db: Path, kind: str, capsys: pytest.CaptureFixture[str]
) -> None:
    db = _timor(ws, improv_db)
    if kind == "bytes":
        _random_bytes(db)
    elif kind == "deep":
        db.write_text(DEEP)
    else:
        doc = json.loads(db.read_text())
        outside = ws / "outside.stl"
        shutil.copy(db.parent / "STLfiles" / "L11.stl", outside)
        for body in doc["modules"][1]["bodies"]:  # module 101 (L11)
            for g in body.get("visual", []) + body.get("collision", []):
                if "file" in g.get("parameters", {}):
                    if kind == "climbs_out":
                        g["parameters"]["file"] = "../outside.stl"
                    else:
                        (db.parent / "STLfiles" / "link.stl").unlink(missing_ok=True)
                        os.symlink(outside, db.parent / "STLfiles" / "link.stl")
                        g["parameters"]["file"] = "STLfiles/link.stl"
        db.write_text(json.dumps(doc))
    out = ws / "out" / "improv"
    line = refused(["assemble", "--module-db", str(db), "--sequence", IMPROV, "--out", str(out)],
                   ws / "out", capsys)  # fmt: skip
    assert str(db) in line
    if kind in ("climbs_out", "symlink_out"):
        assert "module '101'" in line
        assert "leaves the library folder" in line or "outside the library folder" in line


@pytest.mark.parametrize("where", ["a_file", "a_file/robot", "/proc/x"])
def test_assemble_out_not_writable(
    ws: Path, where: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = where if where.startswith("/") else str(ws / where)
    argv = ["assemble", "--modules", "lwa4p_paper", "--sequence", PAPER, "--out", out]
    assert "--out" in refused(argv, ws, capsys)


def test_assemblies_count_is_bounded(ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (MODULES / "sets" / "lwa4p_paper.toml").read_text()
    path = ws / "big.toml"
    path.write_text(text.replace("link350 = 5", "link350 = 1000000000"))
    line = refused(["assemblies", "--modules", str(path), "--count"], ws / "out", capsys)
    assert str(path) in line and "0..32" in line


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["assemblies", "--module-db", "{db}", "--count"], "goes with --inventory counts.toml"),
        (["assemblies", "--modules", "improv_kit", "--inventory", "{inv}", "--count"],
         "--modules improv_kit and --inventory {inv} both name the module set"),
        (["synthesize", "--scene", "door", "--modules", "improv_kit", "--inventory", "{inv}",
          "--out", "{out}"], "--modules improv_kit and --inventory {inv} both name"),
        (["check", "--sequence", "1,21,4,22,12,pen", "--modules", "lwa4p_paper",
          "--inventory", "{inv}", "--task", str(TRAJ)], "--modules lwa4p_paper and --inventory"),
    ],
)  # fmt: skip
def test_module_set_flags_that_conflict_or_lack_their_inventory(
    ws: Path,
    improv_db: Path,
    improv_inventory: Path,
    argv: list[str],
    said: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``assemblies --module-db DB`` alone counted the paper set over DB ('unknown module
    'pb145'' naming lwa4p_paper.toml, a file the user never named) where synthesize says what
    --module-db needs; --modules beside --inventory was silently dropped (the inventory won)."""
    fill = {"db": str(improv_db), "inv": str(improv_inventory), "out": str(ws / "out")}
    line = refused([a.format(**fill) for a in argv], ws / "out", capsys)
    assert said.format(**fill) in line, line


# --- check / synthesize / run: trajectories and robot folders --------------------------------

BAD_TRAJS: dict[str, Callable[[dict[str, np.ndarray]], None]] = {
    "time backwards": lambda a: a.update(t=a["t"][::-1].copy()),
    "time all zero": lambda a: a.update(t=np.zeros_like(a["t"])),
    "t[-1] = inf": lambda a: a["t"].__setitem__(-1, np.inf),
    "nan position": lambda a: a["position"].__setitem__((5, 1), np.nan),
    "zero quaternion": lambda a: a["quaternion"].__setitem__(7, 0.0),
    "deep frames_json": lambda a: a.update(frames_json=np.array(DEEP)),
    "position of 2 columns": lambda a: a.update(position=a["position"][:, :2]),
}


@pytest.mark.parametrize("name", list(BAD_TRAJS))
def test_check_refuses_bad_trajectories(
    ws: Path, robot: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    traj = _traj(ws, BAD_TRAJS[name])
    assert str(traj) in refused(["check", "--robot", str(robot), "--task", str(traj), "--json"],
                                ws / "out", capsys)  # fmt: skip


@pytest.mark.parametrize("name", ["time backwards", "time all zero", "t[-1] = inf"])
def test_synthesize_refuses_bad_trajectories(
    ws: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    traj = _traj(ws, BAD_TRAJS[name])
    argv = ["synthesize", "--task", str(traj), "--modules", "lwa4p_paper", "--ee", "pen",
            "--out", str(ws / "out"), "--quiet"]  # fmt: skip
    assert str(traj) in refused(argv, ws / "out", capsys)


@pytest.mark.parametrize("name", ["nan position", "zero quaternion", "time backwards"])
def test_run_refuses_bad_trajectories(
    ws: Path, robot: Path, name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    traj = _traj(ws, BAD_TRAJS[name])
    argv = ["run", "--robot", str(robot), "--task", str(traj), "--out", str(ws / "out")]
    assert str(traj) in refused(argv, ws / "out", capsys)


@pytest.mark.parametrize("command", ["check", "synthesize", "run"])
def test_truncated_traj(
    ws: Path, robot: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    traj = _truncated(ws, TRAJ)
    argv = {
        "check": ["check", "--robot", str(robot), "--task", str(traj)],
        "synthesize": ["synthesize", "--task", str(traj), "--ee", "pen", "--out", str(ws / "out")],
        "run": ["run", "--robot", str(robot), "--task", str(traj), "--out", str(ws / "out")],
    }[command]
    line = refused(argv, ws / "out", capsys)
    assert str(traj) in line and "BadZipFile" in line


@pytest.mark.parametrize("content", ['{"sequence": ["base", "pen"], "library": "x"}', DEEP])
def test_bad_assembly_json(
    ws: Path, robot: Path, content: str, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = ws / "robot"
    shutil.copytree(robot, folder)
    (folder / "assembly.json").write_text(content)
    line = refused(["check", "--robot", str(folder), "--task", str(TRAJ)], ws / "out", capsys)
    assert str(folder / "assembly.json") in line


@pytest.mark.parametrize("where", ["a_file", "a_file/run", "/proc/x"])
def test_run_out_not_writable(
    ws: Path, robot: Path, where: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = where if where.startswith("/") else str(ws / where)
    argv = ["run", "--robot", str(robot), "--task", str(TRAJ), "--out", out]
    assert "--out" in refused(argv, ws, capsys)


# --- task.toml -------------------------------------------------------------------------------


def _task_toml(ws: Path, edit: Callable[[str], str]) -> Path:
    scene = ws / "scene"
    shutil.copytree(SCENES / "door", scene, ignore=shutil.ignore_patterns("demos"))
    path = scene / "task.toml"
    path.write_text(edit(path.read_text()))
    return path


TOML_EDITS: dict[str, tuple[Callable[[str], str], str]] = {
    "required_dofs": (lambda s: s.replace("required_dof =", "required_dofs ="),
                      "unknown key 'required_dofs'; accepted keys: name, tool, required_dof"),
    "[robott]": (lambda s: s.replace("[robot]", "[robott]"),
                 "unknown key 'robott'; accepted keys: task, robot, scene, frames"),
    "zero base quaternion": (lambda s: s.replace("base_quaternion = [1.0, 0.0, 0.0, 0.0]",
                                                 "base_quaternion = [0, 0, 0, 0]"),
                             "has norm 0"),
    "undecodable": (lambda s: s + "# \udcff", "not UTF-8"),
}  # fmt: skip


@pytest.mark.parametrize("name", list(TOML_EDITS))
def test_synthesize_bad_task_toml(ws: Path, name: str, capsys: pytest.CaptureFixture[str]) -> None:
    edit, needle = TOML_EDITS[name]
    if name == "undecodable":
        path = _task_toml(ws, lambda s: s)
        path.write_bytes(path.read_bytes() + b"\n# \xff\xfe\n")
    else:
        path = _task_toml(ws, edit)
    argv = ["synthesize", "--task", str(TRAJ), "--task-config", str(path),
            "--out", str(ws / "out"), "--quiet"]  # fmt: skip
    line = refused(argv, ws / "out", capsys)
    assert str(path) in line and needle in line


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [('frame = "pick"', 'frame = "pik"', "frame = 'pik' is not a task frame; known: ['pick', "),
     ('grip = "fall"', 'grip = "down"', "grip = 'down'; expected 'rise' or 'fall'"),
     ('frame = "pick"', 'frame = [1, 2]', "frame = [1, 2]: expected a task frame's name")],
)  # fmt: skip
def test_task_events_name_known_frames(
    ws: Path, old: str, new: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = ws / "pp"
    shutil.copytree(SCENES / "pick_place", scene, ignore=shutil.ignore_patterns("demos"))
    path = scene / "task.toml"
    assert old in path.read_text()
    path.write_text(path.read_text().replace(old, new))
    argv = ["synthesize", "--task", str(TRAJ), "--task-config", str(path),
            "--out", str(ws / "out"), "--quiet"]  # fmt: skip
    line = refused(argv, ws / "out", capsys)
    assert str(path) in line and "task.events[" in line and needle in line


TASK_VALUES = {  # [task] line of the door's task.toml -> a malformed value, the message
    "wrench = [0.0, 0.0, 20.0, 0.0, 0.0, 0.0]": (
        'wrench = ["a", 0, 20, 0, 0, 0]', "task.wrench [N, N m]: expected numbers"),
    "samples = 20": ('samples = "20"', "task.samples = '20' must be an integer >= 2"),
    "required_dof = 5": ("required_dof = 5.5", "task.required_dof = 5.5 must be an integer"),
    "free_tool_axis_rotation = true": (
        'free_tool_axis_rotation = "yes"', "free_tool_axis_rotation = 'yes': expected true or"),
    'tool = "pen"': ("tool = 3", "task.tool = 3: expected a non-empty string"),
}  # fmt: skip


@pytest.mark.parametrize("line", list(TASK_VALUES))
def test_task_values_refused_alike_by_every_command(
    ws: Path, robot: Path, line: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """A malformed [task] value is one exit-2 message from synthesize, check and run (run
    accepted a string wrench with a traceback, and string samples or dof silently)."""
    bad, needle = TASK_VALUES[line]
    path = _task_toml(ws, lambda s: s.replace(line, bad, 1))
    out = str(ws / "out")
    for argv in (
        ["synthesize", "--task", str(TRAJ), "--task-config", str(path), "--out", out, "--quiet"],
        ["check", "--robot", str(robot), "--task", str(TRAJ), "--task-config", str(path)],
        ["run", "--robot", str(robot), "--task", str(TRAJ), "--scene", str(path.parent),
         "--timing", "task", "--out", out],
    ):  # fmt: skip
        got = refused(argv, ws / "out", capsys)
        assert str(path) in got and needle in got, got


# --- workers, contexts, demo -----------------------------------------------------------------


@pytest.mark.parametrize("workers", ["0", "-1"])
def test_workers_zero_and_minus_one_alike(
    ws: Path, workers: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["synthesize", "--scene", "door", "--out", str(ws / "out"), f"--workers={workers}"]
    line = refused(argv, ws / "out", capsys)
    assert f"--workers {workers}: out of range; accepted 1..1024" in line
    line = refused(["demo", f"--workers={workers}", "--out", str(ws / "out")], ws / "out", capsys)
    assert f"--workers {workers}: out of range" in line


@pytest.mark.parametrize(("extra", "said"), [
    # both were silently ignored: a local run (exit 0), and an infeasible result (exit 3)
    (["--address", "x:1"], "--address x:1 names a Ray cluster, but the executor is 'local'; "
     "add --executor ray"),
    (["--ee", "gripper"], "[task] tool = 'pen'; drop --ee (the task's tool is used) or give "
     "--ee 'pen'"),
])  # fmt: skip
def test_synthesize_flags_that_conflict(
    ws: Path, extra: list[str], said: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["synthesize", "--task", str(TRAJ), "--task-config", str(SCENES / "door" / "task.toml"),
            "--modules", "lwa4p_paper", "--out", str(ws / "out"), *extra]  # fmt: skip
    assert said in refused(argv, ws / "out", capsys)


def test_check_robot_refuses_a_module_set_beside_it(
    ws: Path, robot: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``check --robot DIR --modules improv_kit`` checked DIR and ignored the set (exit 0)."""
    argv = ["check", "--robot", str(robot), "--modules", "improv_kit", "--task", str(TRAJ)]
    line = refused(argv, ws, capsys)
    assert f"--robot {robot} is rebuilt from its own assembly.json, so --modules would" in line


def test_demo_out_is_a_file(ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "is a file" in refused(["demo", "--out", str(ws / "a_file")], ws, capsys)


@pytest.mark.parametrize(("argv", "needle"), [
    (["--contexts", "0"], "--contexts = 0: out of range; accepted 1..10000"),
    (["--contexts", "100000000"], "accepted 1..10000"),
    (["--workers", "0"], "--workers 0: out of range"),
    # was an internal error (numpy: 'expected non-negative integer')
    (["--seed", "-1"], "--seed = -1: out of range; accepted 0..4294967295"),
])  # fmt: skip
def test_validate_bounds(
    ws: Path, argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    line = refused(["validate", "--scene", "door", "--out", str(ws / "out"), *argv], ws / "out",
                   capsys)  # fmt: skip
    assert needle in line


# --- can.toml --------------------------------------------------------------------------------


def test_discover_undecodable_can_toml(ws: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _random_bytes(ws / "can.toml")
    line = refused(["discover", "--config", str(cfg), "--sequence", PAPER], ws / "out", capsys)
    assert str(cfg) in line


def test_successful_command_replaces_only_its_outputs(
    ws: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The committed side: results land in --out, earlier files stay, no staging is left."""
    out = ws / "out"
    argv = ["assemble", "--modules", "lwa4p_paper", "--sequence", PAPER, "--out", str(out)]
    assert main(argv) == 0
    capsys.readouterr()
    names = {p.name for p in out.iterdir()}
    assert {"previous.txt", "robot.xml", "assembly.json", "meshes"} <= names
    assert not [p for p in ws.rglob("*") if ".staging-" in p.name]
    assert ".staging-" not in (out / "robot.xml").read_text()


@pytest.mark.parametrize(
    ("name", "needle"),
    [("mjcf", "scene.mjcf = '../scene.xml': leaves the scene folder"),
     ("include", "<include> file = '../../elsewhere.xml': leaves the scene folder"),
     ("mesh", "<mesh> file = 'meshes/../../door.stl': leaves the scene folder"),
     ("demos", "task.demos = '../../demos': leaves the scene folder")],
)  # fmt: skip
def test_scene_files_stay_inside_the_scene_folder(
    ws: Path, name: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _task_toml(ws, lambda s: s)
    xml = path.parent / "scene.xml"
    if name == "mjcf":
        shutil.copy(xml, ws / "scene.xml")
        path.write_text(path.read_text().replace('mjcf = "scene.xml"', 'mjcf = "../scene.xml"'))
    elif name == "include":
        xml.write_text(xml.read_text().replace("<worldbody>",
                       '<include file="../../elsewhere.xml"/><worldbody>', 1))  # fmt: skip
    elif name == "mesh":
        xml.write_text(xml.read_text().replace('file="door.stl"', 'file="../../door.stl"'))
    else:
        path.write_text(path.read_text().replace('demos = "demos"', 'demos = "../../demos"'))
    argv = ["synthesize", "--task", str(TRAJ), "--task-config", str(path),
            "--out", str(ws / "out"), "--quiet"]  # fmt: skip
    line = refused(argv, ws / "out", capsys)
    assert re.search(needle.replace("(", r"\(").replace(")", r"\)"), line), line


@pytest.mark.parametrize(("option", "needle"), [
    (["--settle", "nan"], "--settle = nan: out of range; accepted [0, 60]"),
    (["--payload-error", "inf"], "--payload-error = inf: out of range; accepted (-1, 10]"),
    (["--payload", "-1"], "--payload = -1: out of range; accepted [0, 100]"),
    (["--press-force", "nan"], "--press-force = nan: out of range"),
    (["--disturb", "nan@1"], "cannot read force pulse 'nan@1'"),
    (["--disturb", "5@1:0"], "D > 0"),
    (["--disturb", "5@-1"], "T >= 0"),  # before the task: never applied, 'run ok' (exit 0)
    (["--gain", "k_v=inf"], "finite VALUE"),
])  # fmt: skip
def test_run_numbers_have_ranges(
    ws: Path, robot: Path, option: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["run", "--robot", str(robot), "--task", str(TRAJ), "--out", str(ws / "out"), *option]
    assert needle in refused(argv, ws / "out", capsys)


def test_discover_too_few_node_ids_names_the_file(
    ws: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = ws / "can.toml"
    text = (data_dir("configs") / "can_twin.toml").read_text()
    cfg.write_text(re.sub(r"(?m)^node_ids = .*$", "node_ids = [1, 2, 3]", text))
    line = refused(["discover", "--config", str(cfg), "--sequence", PAPER], ws / "out", capsys)
    assert str(cfg) in line and "node_ids lists 3 ids" in line


def test_run_scene_include_outside_is_refused(
    ws: Path, robot: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = ws / "scene"
    shutil.copytree(SCENES / "door", scene, ignore=shutil.ignore_patterns("demos"))
    xml = scene / "scene.xml"
    xml.write_text(
        xml.read_text().replace("<worldbody>", '<include file="/etc/hosts"/><worldbody>', 1)
    )
    argv = ["run", "--robot", str(robot), "--task", str(TRAJ), "--scene", str(scene),
            "--out", str(ws / "out")]  # fmt: skip
    line = refused(argv, ws / "out", capsys)
    assert str(xml) in line and "<include> file = '/etc/hosts': leaves the scene folder" in line


def test_import_demos_out_checked_first_and_kept(
    ws: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _random_bytes(ws / "take1.c3d")
    layout = ws / "layout.toml"
    layout.write_text("# nothing\n")
    argv = ["import-demos", str(rec), "--layout", str(layout), "--out"]
    assert "is a file" in refused([*argv, str(ws / "a_file")], ws, capsys)
    refused([*argv, str(ws / "out")], ws / "out", capsys)


@pytest.mark.parametrize("command", ["check", "synthesize"])
def test_an_unknown_collision_body_names_the_task_toml(
    ws: Path, robot: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # the message named scene.xml ('scene.collision_bodies of .../scene.xml: ...'), not the
    # task.toml whose [scene] collision_bodies lists the body
    path = _task_toml(ws, lambda s: s.replace('collision_bodies = ["door", "door_stand"]',
                                              'collision_bodies = ["dor"]'))  # fmt: skip
    argv = [command, "--task", str(TRAJ), "--task-config", str(path)]
    argv += ["--robot", str(robot)] if command == "check" else ["--out", str(ws / "out"), "--quiet"]
    line = refused(argv, ws / "out", capsys)
    assert f"{path}: [scene] collision_bodies (scene {path.parent / 'scene.xml'}): " in line, line
    assert "scene collision body 'dor' is not a body" in line, line


@pytest.mark.parametrize(
    ("argv", "needle"),
    [(["run", "--robto", "x"], "unrecognized arguments: --robto; and the following arguments "
                               "are required: --robot, --task, --out"),
     (["check", "--task", "t.npz", "--robto=x"],
      "unrecognized arguments: --robto=x; and one of the arguments --robot --sequence is "
      "required")],
)  # fmt: skip
def test_a_misspelt_option_is_named_beside_the_missing_ones(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # argparse reports missing required options first: '--robto x' said only that --robot
    # is required, never naming the typo
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert main(["run", "--rob", "r", "--task", "t"]) == 2  # a unique prefix is no typo
    assert "unrecognized" not in capsys.readouterr().err
