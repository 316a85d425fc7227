"""``flexauto learn`` / ``flexauto reproduce`` through their argparse registration."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import numpy as np
import pytest

from flexauto.cli import pbd_cmds
from flexauto.errors import DemoError, FlexautoError, PbdError

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="flexauto")
    sub = parser.add_subparsers(dest="command", required=True)
    pbd_cmds.register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_learn_and_reproduce(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = tmp_path / "model.npz"
    assert (
        run(["learn", str(SCENES / "door" / "demos"), "--out", str(model), "--components", "8"])
        == 0
    )
    out = capsys.readouterr().out
    assert "components: 8" in out and "log-likelihood:" in out and "importance" in out
    assert run(["learn", str(SCENES / "door" / "demos"), "--out", str(tmp_path / "a.npz")]) == 0
    out = capsys.readouterr().out
    assert "K= 4: held-out error" in out and "K=16: held-out error" in out
    assert "generalization, each demonstration left out" in out and "door_2" in out
    assert "inside the 2σ tube" in out
    assert model.is_file() and model.with_suffix(".png").stat().st_size > 10_000
    from flexauto.pbd.model import TaskModel

    saved = TaskModel.load(model)  # the leave-one-out errors are in the model's metadata
    assert [h["name"] for h in saved.report["heldout"]] == ["door_1", "door_2", "door_3"]
    assert all(h["end_mm"] < 20 and 0 <= h["tube"] <= 1 for h in saved.report["heldout"])
    assert 0.5 < saved.report["tube"] <= 1.0
    traj = tmp_path / "traj.npz"
    rrd = tmp_path / "traj.rrd"
    argv = ["reproduce", str(model), "--frames", str(SCENES / "door" / "frames.json"),
            "--out", str(traj), "--samples", "50", "--duration", "6",
            "--rerun", str(rrd)]  # fmt: skip
    assert run(argv) == 0
    with np.load(traj) as z:
        assert z["t"].shape == (50,) and np.isclose(z["t"][-1], 6.0)
        assert z["position"].shape == (50, 3) and z["quaternion"].shape == (50, 4)
        assert z["covariance"].shape == (50, 6, 6) and "door" in str(z["frames_json"])
    assert traj.with_suffix(".png").is_file() and rrd.stat().st_size > 1000


def test_learn_with_trim_and_grip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demos = tmp_path / "demos"
    shutil.copytree(SCENES / "pick_place" / "demos", demos)
    t0 = float((demos / "pp_11.csv").read_text().splitlines()[1].split(",")[0])
    argv = ["learn", str(demos), "--out", str(tmp_path / "m.npz"), "--components", "6",
            "--trim", f"pp_11={t0 + 0.5}:{t0 + 7.0}"]  # fmt: skip
    assert run(argv) == 0
    assert "pp_11: kept" in (out := capsys.readouterr().out) and "(--trim)" in out
    # which frame's view the other frame explains, and where (pbd/context.py)
    assert "conditioned on where the other frames are" in out
    assert "frame pick: up to" in out and "frame place: up to" in out and "over phases" in out
    assert "after scaling its covariance by" in out
    assert run(["reproduce", str(tmp_path / "m.npz"), "--frames",
                str(SCENES / "pick_place" / "frames.json"),
                "--out", str(tmp_path / "t.npz")]) == 0  # fmt: skip
    with np.load(tmp_path / "t.npz") as z:
        assert z["grip"].shape == (200,) and z["grip"].max() > 0.9


def test_dispatcher_turns_bad_input_into_exit_code_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from flexauto.cli import main

    assert main(["learn", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "flexauto learn: error:" in err and "not a folder" in err


def test_bad_input_raises_flexauto_errors(tmp_path: Path) -> None:
    with pytest.raises(DemoError, match="not a folder"):
        run(["learn", str(tmp_path / "none"), "--out", str(tmp_path / "m.npz")])
    with pytest.raises(PbdError, match="not a flexauto task model"):
        run(["reproduce", str(tmp_path / "none.npz"), "--frames", "f.json"])
    with pytest.raises(SystemExit):
        run(["learn", str(tmp_path), "--components", "zero"])
    with pytest.raises(FlexautoError, match=r"--trim 'x': expected NAME=T0:T1"):
        run(["learn", str(SCENES / "door" / "demos"), "--trim", "x"])


def test_learn_no_context_is_standard_tp_gmm(tmp_path: Path) -> None:
    """Two frames: the default conditions each frame's mean on the other (context_* arrays
    in model.npz, and a reproduction that differs); --no-context writes none."""
    demos = SCENES / "pick_place" / "demos"
    paths = {}
    for name, extra in (("ctx", []), ("plain", ["--no-context"])):
        paths[name] = tmp_path / f"{name}.npz"
        argv = ["learn", str(demos), "--out", str(paths[name]), "--components", "4",
                "--no-validate", *extra]  # fmt: skip
        assert run(argv) == 0
    with np.load(paths["ctx"]) as z, np.load(paths["plain"]) as y:
        assert {"context_gains", "context_phase"} <= set(z.files)
        assert not any(k.startswith("context_") for k in y.files)
    frames = SCENES / "pick_place" / "frames.json"
    p = {}
    for name, path in paths.items():
        out = tmp_path / f"{name}_traj.npz"
        assert run(["reproduce", str(path), "--frames", str(frames), "--out", str(out)]) == 0
        with np.load(out) as z:
            p[name] = np.array(z["position"])
    assert p["ctx"].shape == p["plain"].shape and not np.allclose(p["ctx"], p["plain"])
