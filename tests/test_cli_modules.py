"""``flexauto assemblies | assemble | describe`` from the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.dh import DHRow
from flexauto.assembly.robot_dir import load_robot
from flexauto.cli import main

PAPER = "base,pb145,link350,pb145,link350,pb115,pen"


def test_assemblies_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["assemblies", "--modules", "lwa4p_paper", "--ee", "gripper", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["raw_orderings"] == 9_864_100 and out["assemblies"] == 83
    assert len(out["list"]) == 83 and all(s.endswith(",gripper") for s in out["list"])


def test_assemblies_count_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["assemblies", "--modules", "lwa4p_paper", "--count"]) == 0
    out = capsys.readouterr().out
    assert "9,864,100" in out and "83" in out


def test_console_script_runs() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "flexauto.cli", "assemblies", "--count", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"raw_orderings": 9_864_100, "assemblies": 83}


def test_assemble_writes_loadable_models(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "robot"
    assert (
        main(["assemble", "--modules", "lwa4p_paper", "--sequence", PAPER, "--out", str(out)]) == 0
    )
    model = mujoco.MjModel.from_xml_path(str(out / "robot.xml"))
    assert np.allclose(model.jnt_range[0], [-2.9671, 2.9671])  # radians survive to_xml
    assert np.allclose(model.actuator_ctrlrange[0], [-75.504, 75.504])
    urdf = pin.buildModelFromUrdf(str(out / "robot.urdf"))
    summary = json.loads((out / "assembly.json").read_text())
    names = [j["name"] for j in summary["joints"]]
    assert names == [model.joint(i).name for i in range(model.njnt)]
    assert names == [urdf.names[i] for i in range(1, urdf.njoints)]
    assert summary["sequence"] == PAPER and summary["dof"] == 6
    assert summary["mass"] == pytest.approx(17.24)
    assert summary["reach"] > 1.0
    dh = json.loads((out / "dh.json").read_text())
    rows = [DHRow(**r) for r in dh["rows"]]
    assert len(rows) == 7  # six arm joints and the pen's slide
    # The saved model and the rebuilt assembly agree at a random configuration.
    assembly, _ = load_robot(out)
    assert assembly.sequence == PAPER
    data = mujoco.MjData(model)
    data.qpos[:] = np.linspace(-1, 1, model.nq)
    mujoco.mj_kinematics(model, data)
    from flexauto.assembly.pinocchio_model import build_pinocchio

    assert np.allclose(
        build_pinocchio(assembly).tcp_pose(data.qpos).translation, data.site("tcp").xpos, atol=1e-9
    )


def test_assemble_improv(improv_db: Path, tmp_path: Path) -> None:
    out = tmp_path / "improv"
    assert (
        main(
            [
                "assemble",
                "--module-db",
                str(improv_db),
                "--sequence",
                "1,21,14,22,6,23,15,101",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    model = mujoco.MjModel.from_xml_path(str(out / "robot.xml"))
    assert model.nq == 6 and float(model.body_mass.sum()) == pytest.approx(12.817)
    assert Assembly.from_string("1,21,14,22,6,23,15,101", load_robot(out)[1]).dof == 6


def test_describe_prints_tables(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["describe", "--modules", "lwa4p_paper", "--sequence", PAPER]) == 0
    out = capsys.readouterr().out
    assert "D-H table" in out and "m5_j2" in out and "alpha [rad]" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["assemble", "--modules", "lwa4p_paper", "--sequence", "base,pb145,,pen"], "empty entry"),
        (
            ["assemble", "--modules", "lwa4p_paper", "--sequence", "base,pb999,pen"],
            "unknown module 'pb999'",
        ),
        (
            ["assemble", "--modules", "lwa4p_paper", "--sequence", "base,pb145,pb145,pb145,pen"],
            "uses 3 x 'pb145' but module set 'lwa4p_paper' has 2",
        ),
        (
            ["assemble", "--modules", "lwa4p_paper", "--sequence", "pen,pb145,base"],
            "no distal connector",
        ),
        (
            ["assemble", "--modules", "lwa4p_paper", "--sequence", "base,pb145,link350"],
            "has no tcp",
        ),
        (["assemblies", "--modules", "no_such_set"], "'no_such_set' not found"),
        (["describe", "--robot", "/nonexistent/robot"], "not a robot folder"),
    ],
)
def test_bad_input_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    if argv[0] == "assemble":
        argv = [*argv, "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


@pytest.mark.parametrize(
    ("extra", "named"),
    [(["--sequence", "base,pb145,pen"], "--sequence"), (["--modules", "improv_kit"], "--modules")],
)
def test_describe_robot_refuses_module_flags_beside_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], named: str
) -> None:
    """``describe --robot DIR --sequence S`` described DIR and ignored S (exit 0)."""
    robot = tmp_path / "robot"
    assert (
        main(["assemble", "--modules", "lwa4p_paper", "--sequence", PAPER, "--out", str(robot)])
        == 0
    )
    capsys.readouterr()
    assert main(["describe", "--robot", str(robot), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert (
        f"--robot {robot} is rebuilt from its own assembly.json, so {named} would be ignored" in err
    )
