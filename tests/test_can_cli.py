"""``flexauto discover`` and the hardware flag."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import can
import pytest
from test_can_twin import config

from flexauto.cli import main
from flexauto.errors import BackendError

DOOR = "base,pb145,link350,pb145,link350,pb115,pen"


def _toml(tmp_path: Path, **kw: object) -> Path:
    cfg = config(**kw)
    lines = ["[can]"] + [
        f"{k} = {json.dumps(v)}" for k, v in cfg.to_dict().items() if k != "source"
    ]
    path = tmp_path / "can.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_discover_on_the_twin_prints_assembly_and_dh_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["discover", "--config", str(_toml(tmp_path)), "--sequence", DOOR]) == 0
    out = capsys.readouterr().out
    assert f"discovered {DOOR}" in out and "D-H table" in out and "m5_j2" in out
    assert main(["discover", "--config", str(_toml(tmp_path)), "--sequence", DOOR, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["assembly"] == DOOR and data["modules"][1] == {"module": "pb145", "nodes": [2, 3]}
    assert len(data["dh"]["rows"]) == 7


def test_discover_refuses_a_different_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    swapped = "base,pb115,link350,pb145,link350,pb145,pen"
    code = main(
        ["discover", "--config", str(_toml(tmp_path)), "--sequence", swapped, "--plan", DOOR]
    )
    err = capsys.readouterr().err
    assert code == 2 and DOOR in err and swapped in err and len(err.strip().splitlines()) == 1


def test_backend_can_without_hardware_exits_2_and_opens_no_bus(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_bus(*args: object, **kwargs: object) -> None:
        raise AssertionError("a bus was opened")

    monkeypatch.setattr(can, "Bus", no_bus)
    monkeypatch.setattr(can.interface, "Bus", no_bus)
    assert main(["discover", "--config", str(_toml(tmp_path)), "--backend", "can"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--hardware" in err and len(err.splitlines()) == 1


def test_hardware_without_drives_on_the_bus_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _toml(tmp_path, node_ids=(1, 2), sdo_timeout=0.05)
    assert main(["discover", "--config", str(path), "--backend", "can", "--hardware"]) == 2
    assert "node 1 did not report its identity" in capsys.readouterr().err


def test_bad_config_is_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[can]\nmode = "velocity"\n')
    assert main(["discover", "--config", str(bad), "--sequence", DOOR]) == 2
    assert "mode 'velocity'" in capsys.readouterr().err
    bad.write_text("[can]\nbitrat = 5\n")
    assert main(["discover", "--config", str(bad), "--sequence", DOOR]) == 2
    assert "unknown key(s) ['bitrat']" in capsys.readouterr().err


def test_discover_scans_all_ids_when_the_config_lists_none(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grip = "base,pb145,link350,pb145,link350,pb115,gripper"
    path = _toml(tmp_path, node_ids=(), torque_actual=False)
    assert main(["discover", "--config", str(path), "--sequence", grip, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["assembly"] == grip and len(data["nodes"]) == 10  # one tool node
    assert data["nodes"][-1]["node_axes"] == 2
    assert data["busload"]["extra_bytes"] == [6, 6]


def test_run_arguments_build_a_plant(tmp_path: Path) -> None:
    import argparse

    from flexauto.assembly.assembly import Assembly
    from flexauto.backends.can import CanFault
    from flexauto.cli.can_cmds import add_can_arguments, plant_from_args

    p = argparse.ArgumentParser()
    p.add_argument("--backend", default="mujoco")
    add_can_arguments(p, run=True)
    door = Assembly.from_string(DOOR)
    cfg = str(_toml(tmp_path))
    args = p.parse_args(["--backend", "can-twin", "--config", cfg, "--inject", "fault:2@0.01s"])
    with plant_from_args(args, door) as plant:
        s = plant.read()
        with pytest.raises(CanFault):
            for _ in range(20):
                plant.apply(s.q * 0.0)
                plant.advance()
    args = p.parse_args(["--backend", "can", "--config", cfg])
    with pytest.raises(BackendError, match="--hardware"):
        plant_from_args(args, door)
    args = p.parse_args(["--backend", "can-twin", "--config", cfg, "--dry-run"])
    with plant_from_args(args, door) as plant:
        assert not plant.enabled


# -- flexauto run / twin with the shipped drive-profile configs ------------------------------
REPO = Path(__file__).resolve().parents[1]
POWERBALL = REPO / "configs" / "lwa4p_powerball.toml"
TRAJ = REPO / "tests" / "fixtures" / "control" / "door_traj.npz"


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from flexauto.assembly.assembly import Assembly
    from flexauto.assembly.robot_dir import assembly_summary
    from flexauto.modules.library import ModuleLibrary

    folder = tmp_path_factory.mktemp("robot")
    library = ModuleLibrary.from_folder()
    summary = assembly_summary(Assembly.from_string(DOOR, library), library)
    (folder / "assembly.json").write_text(json.dumps(summary))
    return folder


def _run(robot: Path, out: Path, *extra: str) -> int:
    return main(["run", "--robot", str(robot), "--task", str(TRAJ), "--scene", "door",
                 "--out", str(out), "--quiet", *extra])  # fmt: skip


def test_run_dry_run_discovers_and_enables_nothing(
    robot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = str(POWERBALL)
    code = _run(robot, tmp_path / "dry", "--backend", "can-twin", "--config", cfg, "--dry-run")
    out = capsys.readouterr().out
    assert code == 0
    assert "would enable nodes [3, 4, 5, 6, 7, 8] in mode 7 (interpolated position)" in out
    assert "nothing was enabled" in out and "0x6007" in out
    assert not (tmp_path / "dry" / "run.json").exists()  # no task ran


def test_run_hardware_without_a_usable_interface_is_one_line_exit_2(
    robot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    body = POWERBALL.read_text().replace('interface = "virtual"', 'interface = "socketcan"')
    body = body.replace('channel = "flexauto-lwa4p"', 'channel = "flexauto-no-can9"')
    path = tmp_path / "hw.toml"
    path.write_text(body.replace("profiles/", str(REPO / "configs" / "profiles") + "/"))
    code = _run(robot, tmp_path / "hw", "--backend", "can", "--hardware", "--config", str(path))
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "cannot open CAN interface socketcan:flexauto-no-can9" in err


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--backend", "can-twin", "--inject", "fault:42@1s"], "node 42 is not on the bus"),
        (["--backend", "sim", "--inject", "fault:3@1s"], "--inject: CAN options"),
        (["--backend", "mujoco", "--hardware"], "--hardware: CAN options"),
        # a CAN config with the MuJoCo plant ran without it, silently (exit 0)
        (["--backend", "sim"], "--config: CAN options, but --backend is sim"),
        # --hardware on the twin ran the twin (exit 0) as if it confirmed something
        (["--backend", "can-twin", "--hardware"], "--hardware confirms real drives, but"),
        (["--backend", "can-twin", "--inject", "melt:3@1s"], "is not one of"),
    ],
)
def test_run_refuses_fault_options_before_any_bus_traffic(
    robot: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    words: str,
) -> None:
    code = _run(robot, tmp_path / "x", "--config", str(POWERBALL), *extra)
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err, err


def test_twin_needs_a_robot_or_a_sequence(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["twin", "--config", str(POWERBALL)]) == 2
    assert "--robot" in capsys.readouterr().err


@pytest.mark.slow
def test_run_with_a_node_timeout_exits_4_at_rest_and_keeps_run_json_and_log(
    robot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import numpy as np

    out = tmp_path / "nt"
    code = _run(robot, out, "--backend", "can-twin", "--config", str(POWERBALL),
                "--inject", "node-timeout:5@1.0s")  # fmt: skip
    captured = capsys.readouterr()
    err = captured.err
    assert code == 4 and "node-timeout" in err and "node 5" in err
    assert "in mode 7 (interpolated position): the controller's joint reference is streamed" in (
        captured.out
    )
    assert "CAN: the torque rules judge the torque the drives apply, not the controller's" in (
        captured.out
    )
    doc = json.loads((out / "run.json").read_text())
    stop = doc["can"]["stop"]
    assert doc["backend"] == "can-twin" and doc["can"]["drive_mode"] == 7
    assert doc["torque"]["judged"] == "applied" and "commanded" in doc["torque"]
    assert stop["at_rest"] and stop["time_to_rest_s"] <= 0.3
    assert len(stop["drift"]) == 6 and max(map(abs, stop["drift"])) < 0.05  # [rad]
    with np.load(out / "log.npz") as z:
        t, qd = z["t"], z["qd"]
        applied = z["tau_applied"]  # what the drives applied, up to rest after the fault
    assert applied.shape == (len(t), 7) and np.isfinite(applied).all()
    assert t[-1] > stop["fault_t_s"]  # logged past the fault, until rest
    assert np.max(np.abs(qd[-1, :6])) < 0.01


def test_discover_a_real_lwa4p_from_cia301_identities(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["discover", "--config", str(POWERBALL), "--sequence", DOOR, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert f"discovered {DOOR}" in out and "6 nodes" in out
    assert "modules without a CAN node (from the config): base, link350, link350, pen" in out
    assert "nothing was configured or enabled" in out
    assert "would enable drives [3, 4, 5, 6, 7, 8] in mode 7 (interpolated position)" in out
    assert main(["discover", "--config", str(POWERBALL), "--sequence", DOOR, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["modules"][0] == {"module": "base", "nodes": []}
    assert data["modules"][1] == {"module": "pb145", "nodes": [3, 4]}


def test_run_against_a_dictionary_without_a_required_object_exits_2_naming_it(
    robot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (REPO / "configs" / "devices" / "Schunk_0_63.dcf").read_text(encoding="latin-1")
    (tmp_path / "no_ip.dcf").write_text(text[: text.index("[60C1]")] + text[text.index("[60C2]") :])
    (tmp_path / "pb.toml").write_text('[profile]\nfile = "no_ip.dcf"\nsupported_modes = [7]\n')
    body = POWERBALL.read_text().replace("profiles/powerball.toml", "pb.toml")
    (tmp_path / "can.toml").write_text(body)
    cfg = str(tmp_path / "can.toml")
    code = _run(robot, tmp_path / "x", "--backend", "can-twin", "--config", cfg, "--dry-run")
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "node 3" in err and "0x60C1:1" in err and "no_ip.dcf" in err


def test_discover_dry_run_refuses_what_run_refuses(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # `discover --dry-run` printed "would enable drives [3..8]" over a device file without
    # the controlword, which `run` (and `run --dry-run`) then refused
    text = (REPO / "configs" / "devices" / "Schunk_0_63.dcf").read_text(encoding="latin-1")
    (tmp_path / "no_cw.dcf").write_text(text[: text.index("[6040]")] + text[text.index("[6041]") :])
    (tmp_path / "pb.toml").write_text('[profile]\nfile = "no_cw.dcf"\nsupported_modes = [7]\n')
    body = POWERBALL.read_text().replace("profiles/powerball.toml", "pb.toml")
    (tmp_path / "can.toml").write_text(body)
    code = main(["discover", "--config", str(tmp_path / "can.toml"), "--sequence", DOOR,
                 "--dry-run"])  # fmt: skip
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "node 3" in err and "0x6040" in err and "controlword" in err and "no_cw.dcf" in err
    assert "would enable" not in captured.out
    # the shipped file: the optional objects it lacks are said, as `run --dry-run` says them
    assert main(["discover", "--config", str(POWERBALL), "--sequence", DOOR, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "skipped: nodes [3, 4, 5, 6, 7, 8]: 0x6076 rated torque missing" in out


@pytest.mark.parametrize(("mode", "number"), [("csp", 8), ("cst", 10)])
def test_a_mode_the_device_file_does_not_offer_is_refused_by_discover_and_run(
    robot: Path, tmp_path: Path, mode: str, number: int, capsys: pytest.CaptureFixture[str]
) -> None:
    """SCHUNK's DCF gives 0x6502 = 0x62 (velocity, homing, interpolated position).
    ``discover --dry-run --mode csp`` printed 'would enable drives [3..8] in mode 8' (exit 0)
    where ``run --dry-run --mode csp`` refused it; with ``--mode cst`` both named a missing
    target-torque object instead of the mode the drives do not offer."""
    said = f"mode {number} ("
    offered = "is not supported by every drive; 0x6502 gives {3: [2, 6, 7]"
    for argv in (
        ["discover", "--config", str(POWERBALL), "--sequence", DOOR, "--dry-run"],
        ["run", "--robot", str(robot), "--task", str(TRAJ), "--scene", "door", "--out",
         str(tmp_path / "run"), "--backend", "can-twin", "--config", str(POWERBALL),
         "--dry-run"],
    ):  # fmt: skip
        code = main([*argv, "--mode", mode])
        captured = capsys.readouterr()
        err = captured.err.strip()
        assert code == 2 and len(err.splitlines()) == 1, err
        assert said in err and offered in err and "would enable" not in captured.out, err
        assert f"with --mode {mode})" in err, err  # the flag, not the file, asked for it


def test_a_module_without_a_drive_profile_names_the_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An IMPROV arm (PowerBall modules PB21..PB23, IDs 21..23) on the LWA-4P PowerBall
    config: the error named no file (the config whose [drives] lacks the module) and not
    what to add."""
    robot = tmp_path / "improv"
    assert main(["assemble", "--modules", "improv_kit", "--sequence", "1,21,4,22,5,23,12,pen",
                 "--out", str(robot)]) == 0  # fmt: skip
    capsys.readouterr()
    argv = ["run", "--robot", str(robot), "--task", str(TRAJ), "--scene", "door", "--out",
            str(tmp_path / "run"), "--backend", "can-twin", "--config", str(POWERBALL),
            "--dry-run", "--timing", "task"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"{POWERBALL}: module 21 (PB21) (position 1 of '1,21,4,22,5,23,12,pen')" in err, err
    assert 'add 21 = "<profile TOML>" to [drives] (given for pb115, pb145)' in err, err


SHORT = "base,pb145,link350,pb115,pen"  # 7 CAN nodes; configs/can_twin.toml lists 10


def test_discover_names_node_ids_the_twins_sequence_has_no_node_for(
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    # canopen's 'Transfer aborted by client with code 0x05040000' and 'node 8 did not report
    # its identity: No SDO response received': two lines, no cause named
    cfg = REPO / "configs" / "can_twin.toml"
    assert main(["discover", "--config", str(cfg), "--sequence", SHORT, "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert (
        f"CAN config {cfg}: node_ids lists 10 ids [1, 2, 3, 4, 5, 6, 7, 8, 9, 10], but the "
        f"twin's '{SHORT}' has 7 CAN nodes (nodes [8, 9, 10] would not answer discovery, "
        "which reads every listed id); accepted: node_ids with exactly 7 ids" in err
    ), err
    assert not caplog.records, caplog.records
    assert main(["discover", "--config", str(cfg), "--sequence", DOOR, "--json"]) == 0
    # (flexauto run of SHORT on this config still runs: it reads only its layout's first
    # 7 ids; test_module_dbs runs a 7-node arm so)


def test_the_twin_says_which_node_ids_it_does_not_serve() -> None:
    # it served nodes 1..7 and said nothing of 8..10, which a master's discover then waited for
    cfg = REPO / "configs" / "can_twin.toml"
    cmd = [sys.executable, "-c", "from flexauto.cli import main; raise SystemExit(main())",
           "twin", "--config", str(cfg), "--sequence", SHORT, "--channel", "hfix"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline()]  # printed once it is serving, the note right after
    finally:
        proc.terminate()  # the twin ends cleanly on SIGTERM ('twin stopped')
        proc.wait(10)
    lines += proc.stdout.read().splitlines()  # (communicate would skip what readline buffered)
    assert "twin serving 7 nodes [1, 2, 3, 4, 5, 6, 7]" in lines[0], lines
    assert (
        f"twin: node_ids 8, 9, 10 of {cfg} have no node in '{SHORT}' (7 CAN nodes): flexauto "
        "run takes the first 7 ids; flexauto discover reads all 10 and fails" in lines[1]
    ), lines


def test_a_node_that_does_not_answer_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    # canopen logged its own abort ('Transfer aborted by client with code 0x05040000', on
    # stderr where logging is not set up) before our error naming the node
    path = _toml(tmp_path, node_ids=(1, 2), sdo_timeout=0.05)
    assert main(["discover", "--config", str(path), "--backend", "can", "--hardware"]) == 2
    assert "node 1 did not report its identity" in capsys.readouterr().err
    aborts = [r for r in caplog.records if "Transfer aborted" in r.getMessage()]
    assert not aborts, aborts
