"""Synthesis that also checks the other situations a robot will be run in (``contexts``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import Candidate, Elimination
from flexauto.synthesis.pipeline import CONTEXT_STAGES, EvalContext, evaluate, evaluate_timed
from flexauto.synthesis.task import SynthesisTask

PAPER_PEN = ("base", "pb145", "link350", "pb145", "link350", "pb115", "pen")


@pytest.fixture(scope="module")
def door() -> SynthesisTask:
    return SynthesisTask.from_scene("door")


def _ctx(task: SynthesisTask, library: ModuleLibrary, **contexts: SynthesisTask) -> EvalContext:
    return EvalContext(
        task, str(Path(library.root)), bool(library.repairs), tuple(contexts.items())
    )


def test_a_context_out_of_reach_eliminates_and_is_named(
    door: SynthesisTask, library: ModuleLibrary
) -> None:
    far = replace(door, position=np.asarray(door.position) + np.array([2.0, 0.0, 0.0]))
    res = evaluate(_ctx(door, library, far=far), PAPER_PEN)
    assert isinstance(res, Elimination)
    assert res.stage == "kinematic+static" == CONTEXT_STAGES[0]
    assert res.reason.startswith("context far: pose at t=0.000 s (step 0) not reached")


def test_a_context_equal_to_the_task_changes_nothing(
    door: SynthesisTask, library: ModuleLibrary
) -> None:
    alone, _ = evaluate_timed(_ctx(door, library), PAPER_PEN)
    both, times = evaluate_timed(_ctx(door, library, same=door), PAPER_PEN)
    assert isinstance(alone, Candidate) and isinstance(both, Candidate)
    assert set(times) == {"kinematic+static", "collision", "time scaling", "dynamics"}
    assert np.array_equal(alone.q_path, both.q_path)  # ranked on the task itself
    assert alone.trajectory is not None and both.trajectory is not None
    assert alone.metrics["duration"] == both.metrics["duration"]


def _moved_copy(src: Path, dst: Path, shift: tuple[float, float, float]) -> Path:
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    arrays["position"] = arrays["position"] + np.asarray(shift)
    np.savez(dst, **arrays)
    return dst


DOOR_TRAJ = Path(__file__).resolve().parent / "fixtures" / "control" / "door_traj.npz"


def test_cli_also_checks_another_situation_and_names_it(tmp_path: Path, capsys) -> None:
    from flexauto.cli import main
    from flexauto.synthesis.task import scenes_dir

    far = _moved_copy(DOOR_TRAJ, tmp_path / "far.npz", (2.0, 0.0, 0.0))
    out = tmp_path / "syn"
    code = main(["synthesize", "--task", str(DOOR_TRAJ),
                 "--task-config", str(scenes_dir() / "door" / "task.toml"), "--also", str(far),
                 "--out", str(out), "--workers", "1", "--closed-loop", "0", "--quiet"])  # fmt: skip
    assert code == 3  # two meters away: no assembly reaches it
    doc = __import__("json").loads((out / "synthesis.json").read_text())
    assert doc["best"] is None and any("contexts far" in n for n in doc["notes"])
    reasons = [e["reason"] for e in doc["eliminated"].values() if e["stage"] == "kinematic+static"]
    assert reasons and all(r.startswith("context far: ") for r in reasons if "context" in r)
    assert any(r.startswith("context far: pose at t=") for r in reasons)
    capsys.readouterr()


def test_cli_also_refuses_two_files_of_one_name(tmp_path: Path, capsys) -> None:
    from flexauto.cli import main

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    one = _moved_copy(DOOR_TRAJ, tmp_path / "a" / "x.npz", (0.0, 0.0, 0.0))
    two = _moved_copy(DOOR_TRAJ, tmp_path / "b" / "x.npz", (0.01, 0.0, 0.0))
    out = tmp_path / "syn"
    code = main(["synthesize", "--scene", "door", "--also", str(one), "--also", str(two),
                 "--out", str(out), "--quiet"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "also named 'x'" in err[0] and not out.exists()


def test_cli_also_takes_several_files_after_one_flag() -> None:
    # the README writes `--also TRAJ.npz ...`: 'unrecognized arguments' for the second file
    from flexauto.cli import build_parser

    args = build_parser().parse_args(["synthesize", "--scene", "door", "--also", "a.npz",
                                      "b.npz", "--also", "c.npz", "--out", "o"])  # fmt: skip
    assert args.also == [Path("a.npz"), Path("b.npz"), Path("c.npz")]
    assert build_parser().parse_args(["synthesize", "--scene", "door", "--out", "o"]).also == []
