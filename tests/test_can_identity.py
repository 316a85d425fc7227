"""Which CAN drive sits in which joint module: the identity (0x1018) a config's [drives],
the drive profile and the module data expect, the declared sequence placing the modules of
a vendor's database (the IMPROV kit, which carries no CAN identity) on the drives found, and
the refusals that name the node, the identity expected and found, and the config line."""

from __future__ import annotations

import json
import uuid
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can import AssemblyMismatch, CanConfig, make_can_plant
from flexauto.backends.can.discovery import modules_from_drives
from flexauto.backends.can.drive_identity import DriveIdentity
from flexauto.backends.can.factory import discover_bus, expected_identities
from flexauto.backends.can.od import DEVICE_TYPE_DRIVE, NodeIdentity
from flexauto.backends.can.profile import DriveProfile
from flexauto.cli import main
from flexauto.errors import BackendError
from flexauto.modules.sets import ModuleSet

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
IMPROV = CONFIGS / "improv_powerball.toml"
KIT = "1,21,4,22,5,23,6,8,14,29,15,12,pen"  # the IMPROV door best (PB21, PB22, PB23, PB24)
SWAPPED = "1,22,4,21,5,23,6,8,14,29,15,12,pen"  # PB22 where the plan has PB21
# test values: vendor 0x9A is Elmo's (its EDS), the product codes are made up for the test
WITH_IDS = {
    "21": '21 = { profile = "profiles/powerball.toml", vendor_id = 0x9A, product_code = 0x21 }',
    "22": '22 = { profile = "profiles/powerball.toml", vendor_id = 0x9A, product_code = 0x22 }',
}


@pytest.fixture(scope="module")
def kit() -> ModuleSet:
    return ModuleSet.load("improv_kit")


def _config_file(folder: Path, lines: dict[str, str] | None = None) -> Path:
    """A copy of the shipped IMPROV config on a channel of its own, [drives] lines replaced."""
    text = IMPROV.read_text().replace('"flexauto-improv"', f'"id-{uuid.uuid4().hex[:8]}"')
    out = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        out.append((lines or {}).get(key, line) if "profiles/" in line else line)
    (folder / "profiles").symlink_to(CONFIGS / "profiles")
    path = folder / "improv.toml"
    path.write_text("\n".join(out) + "\n")
    return path


def _line(path: Path, key: str) -> str:
    n, text = next(
        (n, t) for n, t in enumerate(path.read_text().splitlines(), 1) if t.startswith(f"{key} =")
    )
    return f"{path} line {n}: {text.split('#')[0].strip()}"


def test_the_device_file_or_the_profile_says_what_identity_a_drive_reports(tmp_path: Path) -> None:
    elmo = DriveProfile.load(CONFIGS / "profiles" / "elmo_gold.toml")
    assert (elmo.vendor_id, elmo.product_code) == (0x9A, 0x30923)  # Elmo's [DeviceInfo]
    assert "VendorNumber of Elmo.dcf" in elmo.identity_from
    pb = DriveProfile.load(CONFIGS / "profiles" / "powerball.toml")
    assert (pb.vendor_id, pb.product_code) == (None, None)  # SCHUNK's DCF leaves 0x1018 blank
    (tmp_path / "devices").symlink_to(CONFIGS / "devices")
    (tmp_path / "p").mkdir()
    own = tmp_path / "p" / "own.toml"
    own.write_text(
        '[profile]\nfile = "../devices/Schunk_0_63.dcf"\nvendor_id = 0x1234\nproduct_code = 7\n'
    )
    p = DriveProfile.load(own)
    assert (p.vendor_id, p.product_code) == (
        0x1234,
        7,
    ) and "vendor_id of own.toml" in p.identity_from
    for bad in ("-1", '"0x12"', "true", "0x100000000"):
        own.write_text(f'[profile]\nfile = "../devices/Schunk_0_63.dcf"\nvendor_id = {bad}\n')
        with pytest.raises(
            BackendError, match=r"vendor_id = .* must be an integer in 0\.\.0xFFFFFFFF"
        ):
            DriveProfile.load(own)


def test_drives_entries_give_identity_and_line(tmp_path: Path, kit: ModuleSet) -> None:
    path = _config_file(tmp_path, WITH_IDS)
    cfg = CanConfig.load(path)
    assert cfg.modules == "improv_kit" and cfg.sequence == KIT
    entry = next(d for d in cfg.drives if d.module == "21")
    assert (entry.vendor_id, entry.product_code) == (0x9A, 0x21)
    assert entry.line == _line(path, "21") and "product_code = 0x21" in entry.line
    assert dict(cfg.profiles)["21"] == str((CONFIGS / "profiles" / "powerball.toml").resolve())
    modules = Assembly.from_string(KIT, kit.library).modules
    expected = expected_identities(modules, cfg)
    assert set(expected) == {"21", "22", "23", "29"}
    assert (expected["21"].vendor_id, expected["21"].product_code) == (0x9A, 0x21)
    assert (
        expected["21"].source == "[drives]" and expected["21"].text() == "vendor 0x9A, product 0x21"
    )
    assert not expected["23"].known and expected["23"].text() == "vendor any, product any"


@pytest.mark.parametrize(
    ("line", "words"),
    [
        ("21 = 5", "accepted: a profile TOML path, or { profile ="),
        ('21 = { profile = "profiles/powerball.toml", colour = 1 }', "unknown key(s) ['colour']"),
        (
            '21 = { profile = "profiles/powerball.toml", product_code = -3 }',
            "accepted: an integer in 0..0xFFFFFFFF",
        ),
        ("21 = { vendor_id = 3 }", "accepted: a profile TOML path"),
        # a misspelt profile path: was 'drive profile ... does not exist', naming no config
        ('21 = "profiles/powerbal.toml"', "[drives] 21 ("),
        # a file that is no TOML: was '/etc/passwd: not valid TOML: ...', naming no config
        ('21 = "/etc/passwd"', "drive profile /etc/passwd is no TOML file (Expected '='"),
    ],
)
def test_bad_drives_entries_are_refused_naming_the_line(
    tmp_path: Path, line: str, words: str
) -> None:
    path = _config_file(tmp_path, {"21": line})
    with pytest.raises(BackendError) as err:
        CanConfig.load(path)
    assert words in str(err.value) and f"{path} line 34" in str(err.value), err.value


def test_the_improv_best_is_discovered_on_its_twin(kit: ModuleSet, tmp_path: Path) -> None:
    """The kit carries no CAN identity: the declared sequence places PB21..PB24 on the eight
    PowerBall nodes in bus order (was: 'vendor 0x0 ... no joint module of the library', or
    the four modules all found as PB21)."""
    cfg = CanConfig.load(_config_file(tmp_path))
    twin = Assembly.from_string(KIT, kit.library)
    assembly, idents, modules = discover_bus(cfg, twin_assembly=twin)
    assert assembly.sequence == KIT and [i.node_id for i in idents] == list(range(3, 11))
    drives = [(m, ids) for m, ids in modules if ids]
    assert drives == [("21", (3, 4)), ("22", (5, 6)), ("23", (7, 8)), ("29", (9, 10))]


def test_a_drive_that_reports_another_identity_is_refused_naming_node_and_line(
    kit: ModuleSet, tmp_path: Path
) -> None:
    path = _config_file(tmp_path, WITH_IDS)
    cfg = CanConfig.load(path)
    plan = Assembly.from_string(KIT, kit.library)
    other = Assembly.from_string(SWAPPED, kit.library)  # the twin's first module is PB22
    assert cfg.period == pytest.approx(0.0025)  # 8 axes: 400 Hz (75.8 % of 1 Mbit/s)
    with pytest.raises(AssemblyMismatch) as err:
        make_can_plant(plan, cfg, twin_assembly=other, library=kit.library)
    text = str(err.value)
    assert text.startswith("node 3 reports vendor 0x9A, product 0x22 (0x1018)"), text
    assert "puts axis 1 of module 21 (PB21) (position 1) there" in text
    assert f"report vendor 0x9A, product 0x21 (from [drives]; {_line(path, '21')})" in text
    assert text.endswith("that is what the drives of 22 (PB22) report; drives not enabled")


def _ident(node: int, vendor: int = 0, product: int = 0) -> NodeIdentity:
    return NodeIdentity(node, DEVICE_TYPE_DRIVE, vendor, product, 1, node, 0, 0, 0)


def test_the_drive_count_must_be_the_declared_joint_modules(kit: ModuleSet) -> None:
    modules = Assembly.from_string(KIT, kit.library).modules
    unknown = {
        name: DriveIdentity(name, None, None, "nothing gives it", f"[drives] {name}")
        for name in ("21", "22", "23", "29")
    }
    eight = [_ident(n, 7, 9) for n in range(3, 11)]  # any identity: nothing to check it by
    got = modules_from_drives(eight, modules, unknown)
    assert [m for m, _ in got] == KIT.split(",") and got[9] == ("29", (9, 10))
    with pytest.raises(AssemblyMismatch) as err:
        modules_from_drives(eight[:6], modules, unknown)
    assert str(err.value) == (
        f"the bus has 6 drive nodes (3, 4, 5, 6, 7, 8), the declared sequence {KIT} 8 (module "
        "29 (PB24) at position 9 has no node for axis 1 of 2); drives not enabled"
    )
    with pytest.raises(AssemblyMismatch, match=r"nodes 11, 12 belong to no module of it"):
        modules_from_drives([*eight, _ident(11), _ident(12)], modules, unknown)


def test_discover_the_improv_kit_says_what_is_not_checked_and_how(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _config_file(tmp_path)
    assert main(["discover", "--config", str(path), "--sequence", KIT]) == 0
    out = capsys.readouterr().out
    assert f"discovered {KIT}" in out and "(8 DOF, 8 nodes on virtual:" in out
    assert "identity NOT checked for 21 (PB21), 22 (PB22), 23 (PB23), 29 (PB24)" in out
    want = _line(path, "21") + ' = { profile = "profiles/powerball.toml", vendor_id = 0x0,'
    assert want.replace(': 21 = "profiles/powerball.toml" =', ": 21 =") in out, out
    assert "bus load 75.8 % of 1000 kbit/s: 8 axes at 400 Hz" in out and "(fits)" in out


def test_discover_with_identities_checks_them_and_refuses_the_wrong_drive_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _config_file(tmp_path, WITH_IDS)
    assert main(["discover", "--config", str(path), "--sequence", KIT]) == 0
    out = capsys.readouterr().out
    assert "drives of 21 (PB21): vendor 0x9A, product 0x21 (from [drives]), as expected" in out
    assert "identity NOT checked for 23 (PB23), 29 (PB24)" in out
    assert main(["discover", "--config", str(path), "--sequence", SWAPPED]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "node 3 reports vendor 0x9A, product 0x22 (0x1018)" in err
    assert _line(path, "21") in err and "module 21 (PB21)" in err


def test_run_dry_run_of_the_improv_best_on_its_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    robot = tmp_path / "kit"
    assert (
        main(["assemble", "--modules", "improv_kit", "--sequence", KIT, "--out", str(robot)]) == 0
    )
    path = _config_file(tmp_path)
    traj = REPO / "tests" / "fixtures" / "control" / "door_traj.npz"
    argv = ["run", "--robot", str(robot), "--task", str(traj), "--scene", "door", "--out",
            str(tmp_path / "run"), "--backend", "can-twin", "--config", str(path), "--dry-run",
            "--timing", "task"]  # fmt: skip
    capsys.readouterr()
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"dry run: discovered {KIT}" in out
    assert "would enable nodes [3, 4, 5, 6, 7, 8, 9, 10] in mode 7 (interpolated position)" in out
    assert "bus load 75.8 %" in out and "nothing was enabled" in out


def test_the_improv_best_on_built_in_dictionaries_is_discovered_by_the_run(kit: ModuleSet) -> None:
    """Without [drives] every module has a node reporting its type ID (timor: its ID, vendor
    0): the run matched them against the shipped library only ('node 1 reports module type 1
    (vendor 0x0, product 0), which no module of the library has')."""
    base = CanConfig.load(CONFIGS / "can_twin.toml")
    cfg = base.with_(channel=f"id-{uuid.uuid4().hex[:8]}", rate=400.0, node_ids=())
    plan = Assembly.from_string(KIT, kit.library)
    with make_can_plant(plan, cfg, enable=False) as plant:
        assert [name for name, _ in plant.discovered] == KIT.split(",")
        assert [d.node_id for d in plant.drives] == [2, 3, 5, 6, 8, 9, 13, 14]
        assert plant.mode == 10 and plant.busload.load == pytest.approx(0.758)


# PowerBalls (mode 7): the twin's drive model closes the position loop, 1.9-2.4 mm RMS on the
# IMPROV best (the paper arm: 0.6-1.0 mm), so a pressing bar of 1 mm RMS (in flight on
# 2026-12-15) fails it by name; Elmo drives in CST (the generated controller): 0.18 mm, ok.
@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "mode", "nodes", "rms", "failures"),
    [
        ("improv_powerball.toml", 7, list(range(3, 11)), 3.0, ("", "pressing off its path")),
        ("improv_elmo.toml", 10, list(range(1, 9)), 0.5, ("",)),
    ],
)
def test_the_improv_best_runs_the_door_on_its_drive_twins(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    mode: int,
    nodes: list[int],
    rms: float,
    failures: tuple[str, ...],
) -> None:
    robot = tmp_path / "kit"
    assert (
        main(["assemble", "--modules", "improv_kit", "--sequence", KIT, "--out", str(robot)]) == 0
    )
    path = tmp_path / name
    path.write_text(
        (CONFIGS / name).read_text().replace('channel = "', f'channel = "{uuid.uuid4().hex[:6]}-')
    )
    (tmp_path / "profiles").symlink_to(CONFIGS / "profiles")
    traj = REPO / "tests" / "fixtures" / "control" / "door_traj.npz"
    argv = ["run", "--robot", str(robot), "--task", str(traj), "--scene", "door", "--out",
            str(tmp_path / "run"), "--backend", "can-twin", "--config", str(path)]  # fmt: skip
    capsys.readouterr()
    code = main(argv)
    out = capsys.readouterr().out
    assert f"CAN: drives {nodes} in mode {mode}" in out
    run = json.loads((tmp_path / "run" / "run.json").read_text())
    assert code == (0 if run["failure"] == "" else 3), out
    assert run["failure"] == "" or run["failure"].startswith(failures[1:]), run["failure"]
    assert run["sequence"] == KIT and not run["fault"]
    assert run["can"]["discovered"][1] == ["21", nodes[:2]]
    checked = run["can"]["drive_identity"]["21"]["expected"]
    assert checked == ("vendor 0x9A, product 0x30923" if mode == 10 else "vendor any, product any")
    stats = run["can"]["stats"]
    assert stats["missed_cycles"] == 0 and run["can"]["config"]["rate"] == 400.0
    with np.load(tmp_path / "run" / "log.npz") as log:
        dt = np.diff(log["t"])
    assert np.allclose(dt, 0.0025)  # the loop ran at the config's 400 Hz
    assert run["tracking"]["position_error_mm"]["rms"] < rms  # PowerBall 1.9-2.3, Elmo 0.18 mm


def test_the_twin_serves_a_sequence_of_the_configs_module_set(tmp_path: Path) -> None:
    """``flexauto twin --config configs/improv_powerball.toml --sequence KIT`` read the
    sequence in the shipped fragments ('unknown module '1'')."""
    from flexauto.backends.can.serve import serve_twin

    cfg = CanConfig.load(_config_file(tmp_path))
    with serve_twin(cfg, sequence=KIT) as twin:
        assert [d.node.node_id for d in twin.drives] == list(range(3, 11))
        assert [d.node.module for d in twin.drives][::2] == ["21", "22", "23", "29"]


def test_discover_on_elmo_drives_checks_the_identity_their_eds_gives(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    text = (CONFIGS / "improv_elmo.toml").read_text()
    path = tmp_path / "elmo.toml"
    path.write_text(text.replace('"flexauto-improv-elmo"', f'"e-{uuid.uuid4().hex[:8]}"'))
    (tmp_path / "profiles").symlink_to(CONFIGS / "profiles")
    assert main(["discover", "--config", str(path), "--sequence", KIT]) == 0
    out = capsys.readouterr().out
    for module in ("21 (PB21)", "22 (PB22)", "23 (PB23)", "29 (PB24)"):
        assert f"drives of {module}: vendor 0x9A, product 0x30923 (from elmo_gold" in out
    assert "NOT checked" not in out and "bus load 69.4 %" in out


def test_drives_that_are_not_the_ones_the_config_names_are_refused(
    kit: ModuleSet, tmp_path: Path
) -> None:
    """The master expects Elmo Gold drives (their EDS says 0x9A / 0x30923); the bus has
    PowerBalls, which report what their module data says (the timor kit: nothing, 0)."""
    elmo = CanConfig.load(CONFIGS / "improv_elmo.toml")
    powerballs = CanConfig.load(_config_file(tmp_path)).with_(node_ids=elmo.node_ids)
    plan = Assembly.from_string(KIT, kit.library)
    with pytest.raises(AssemblyMismatch) as err:
        make_can_plant(plan, elmo, twin_config=powerballs, enable=False)
    text = str(err.value)
    assert text.startswith("node 1 reports vendor 0x0, product 0x0 (0x1018)"), text
    assert "module 21 (PB21) (position 1) there, whose drives report vendor 0x9A, product " in text
    assert (
        "0x30923 (from elmo_gold.toml: VendorNumber of Elmo.dcf, ProductNumber of Elmo.dcf;" in text
    )
    assert f'{CONFIGS / "improv_elmo.toml"} line 26: 21 = "profiles/elmo_gold.toml")' in text


def test_a_drive_profile_with_another_gear_than_the_module_is_refused(kit: ModuleSet) -> None:
    """Elmo units are motor counts: the profile's gear must be the joint's. lwa4p_elmo.toml
    put pb115 (gear 100) on the gear-160 profile, 1.6 x off on real drives."""
    from flexauto.backends.can.layout import bus_layout
    from flexauto.backends.can.profile import load_profiles

    profiles = load_profiles(
        [(m, str(CONFIGS / "profiles" / "elmo_gold.toml")) for m in ("21", "22", "23", "29")]
    )
    with pytest.raises(BackendError) as err:
        bus_layout(Assembly.from_string(KIT, kit.library), (), profiles)
    assert "elmo_gold.toml: gear 160, but joint 23_joint_1 of module 23 (PB23) has gear 100" in str(
        err.value
    )
    assert "give that module a profile with gear = 100 in [drives]" in str(err.value)
    door = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")
    shipped = CanConfig.load(CONFIGS / "lwa4p_elmo.toml")
    nodes = bus_layout(door, shipped.node_ids, load_profiles(shipped.profiles))
    assert [n.profile.gear for n in nodes if n.profile] == [160.0] * 4 + [100.0] * 2


def test_discover_json_says_which_identities_are_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _config_file(tmp_path, WITH_IDS)
    assert main(["discover", "--config", str(path), "--sequence", KIT, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)["drive_identity"]
    assert data["21"] == {"expected": "vendor 0x9A, product 0x21", "checked": True,
                          "from": "[drives]", "line": _line(path, "21")}  # fmt: skip
    assert data["29"]["checked"] is False and data["29"]["expected"] == "vendor any, product any"


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_the_declared_sequence_is_what_its_own_drives_give_back(
    kit: ModuleSet, data: st.DataObject
) -> None:
    """Invariant: nodes reporting what each module's drives are expected to report give the
    declared modules back, node by node in bus order; change one known field of one node and
    that node is refused by its id."""
    lib = kit.library
    joints = ["21", "22", "23", "29"]
    names = data.draw(st.lists(st.sampled_from([*joints, "4", "5", "6"]), min_size=1, max_size=8))
    modules = [lib[n] for n in names]
    u32 = st.integers(0, 0xFFFF_FFFF)
    expected = {
        j: DriveIdentity(j, data.draw(st.none() | u32), data.draw(st.none() | u32), "test", j)
        for j in joints
    }
    idents = []
    for m in modules:
        e = expected.get(m.name)
        for _ in m.active_joints:
            assert e is not None
            vendor = e.vendor_id if e.vendor_id is not None else data.draw(u32)
            product = e.product_code if e.product_code is not None else data.draw(u32)
            idents.append(_ident(len(idents) + 1, vendor, product))
    got = modules_from_drives(idents, modules, expected)
    assert [m for m, _ in got] == names
    assert [n for _, ids in got for n in ids] == [i.node_id for i in idents]
    known = [(k, i) for k, i in enumerate(idents) if expected[_module_of(got, i.node_id)].known]
    if known:
        k, ident = data.draw(st.sampled_from(known))
        e = expected[_module_of(got, ident.node_id)]
        wrong = (
            _ident(ident.node_id, (ident.vendor_id + 1) % 2**32, ident.product_code)
            if e.vendor_id is not None
            else _ident(ident.node_id, ident.vendor_id, (ident.product_code + 1) % 2**32)
        )
        with pytest.raises(AssemblyMismatch, match=rf"^node {ident.node_id} reports vendor "):
            modules_from_drives([*idents[:k], wrong, *idents[k + 1 :]], modules, expected)


def _module_of(grouping: tuple[tuple[str, tuple[int, ...]], ...], node: int) -> str:
    return next(m for m, ids in grouping if node in ids)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            'drives = "profiles/powerball.toml"\n',
            "[drives] maps module names to profile TOML paths",
        ),
        (
            '[assembly]\nsequence = "1,21,pen"\nrobot = "x"\n',
            "[assembly] has ['robot', 'sequence']; known: sequence, modules",
        ),
    ],
)
def test_bad_drives_or_assembly_tables_are_refused(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(
        text + '[can]\nchannel = "x"\n'
        if text.startswith("drives")
        else '[can]\nchannel = "x"\n' + text
    )
    with pytest.raises(BackendError) as err:
        CanConfig.load(path)
    assert words in str(err.value) and str(path) in str(err.value), err.value


def test_a_rate_the_twin_cannot_step_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The bus-load refusal of 8 axes at 500 Hz suggests 'at most 422 Hz'; 422 Hz is no whole
    number of 0.5 ms physics steps (was: 'control period 0.0023696... s is not a multiple of
    the physics timestep 0.0005 s', naming neither the config nor a rate that works)."""
    path = _config_file(tmp_path)
    path.write_text(path.read_text().replace("rate = 400.0", "rate = 422.0"))
    assert main(["discover", "--config", str(path), "--sequence", KIT]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith(
        f"CAN config {path}: rate 422 Hz is a period of 2.37 ms, not a whole number of the "
        "twin's 0.5 ms physics steps; accepted: 2000 / k Hz, e.g. 400 or 500 Hz"
    ), err


def test_plan_declares_the_modules_where_the_config_has_no_sequence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A config for any robot of the kit ([drives] and [assembly] modules, no sequence):
    --plan places the modules on the drives, so the wrong drive is named (it was placed by
    the twin's own sequence, which a real bus does not have)."""
    path = _config_file(tmp_path, WITH_IDS)
    path.write_text(path.read_text().replace(f'sequence = "{KIT}"\n', ""))
    argv = ["discover", "--config", str(path), "--sequence", SWAPPED, "--plan", KIT]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "node 3 reports vendor 0x9A, product 0x22 (0x1018)" in err, err
    assert main(["discover", "--config", str(path), "--sequence", KIT, "--plan", KIT]) == 0
    assert f"discovered {KIT}" in capsys.readouterr().out


def test_drives_may_name_a_module_by_its_database_name(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kit: ModuleSet
) -> None:
    lines = {
        "21": 'PB21 = "profiles/powerball.toml"',
        "22": WITH_IDS["22"].replace("22 =", "PB22 =", 1),
    }
    path = _config_file(tmp_path, lines)
    expected = expected_identities(
        Assembly.from_string(KIT, kit.library).modules, CanConfig.load(path)
    )
    assert (expected["22"].vendor_id, expected["22"].product_code) == (0x9A, 0x22)
    assert main(["discover", "--config", str(path), "--sequence", KIT]) == 0
    out = capsys.readouterr().out
    assert f'{path} line 34: PB21 = {{ profile = "profiles/powerball.toml", vendor_id = 0x0,' in out
    assert "drives of 22 (PB22): vendor 0x9A, product 0x22 (from [drives]), as expected" in out


def test_a_run_api_plant_at_another_period_than_the_bus_names_the_fix(kit: ModuleSet) -> None:
    from flexauto.assembly.mjcf import build_mjmodel
    from flexauto.backends.can import make_twin
    from flexauto.backends.mujoco_plant import MujocoPlant, PlantOptions

    cfg = CanConfig.load(IMPROV)
    plan = Assembly.from_string(KIT, kit.library)
    plant = MujocoPlant(build_mjmodel(plan), plan, PlantOptions())  # 500 Hz
    try:
        with pytest.raises(BackendError) as err:
            make_twin(plan, cfg, plant)
    finally:
        plant.close()
    assert f"differs from the CAN rate 400 Hz (config {IMPROV})" in str(err.value)
    assert "PlantOptions(control_period=0.0025)" in str(err.value)


def test_a_drives_entry_for_no_module_of_the_kit_is_named(kit: ModuleSet, tmp_path: Path) -> None:
    """A misspelt module in [drives] ('PB99' beside PB21..PB24) was silently ignored by
    discover, twin and run; it is refused naming the entry, its line and the kit's joint
    modules, on every path that reads the drives."""
    extra = '21 = "profiles/powerball.toml"\nPB99 = "profiles/powerball.toml"'
    path = _config_file(tmp_path, {"21": extra})
    cfg = CanConfig.load(path)
    robot = Assembly.from_string(KIT, kit.library)
    words = f"[drives] PB99 ({_line(path, 'PB99')}) names no module of the robot"
    for call in (
        lambda: expected_identities(robot.modules, cfg),
        lambda: make_can_plant(robot, cfg, enable=False),
    ):
        with pytest.raises(BackendError) as err:
            call()
        assert words in str(err.value) and "29 (PB24)" in str(err.value), err.value
    code = main(["discover", "--config", str(path), "--dry-run", "--sequence", KIT])
    assert code == 2
    # the entries of the shipped config all name modules of its kit
    (tmp_path / "ok").mkdir()
    assert expected_identities(robot.modules, CanConfig.load(_config_file(tmp_path / "ok")))


def test_the_lock_step_twin_on_another_interface_names_the_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _config_file(tmp_path)
    path.write_text(path.read_text().replace('interface = "virtual"', 'interface = "virtal"'))
    assert main(["discover", "--config", str(path), "--dry-run", "--sequence", KIT]) == 2
    err = capsys.readouterr().err
    assert f"error: CAN config {path}: interface = 'virtal': the lock-step" in err, err


def test_an_unknown_module_of_the_declared_sequence_names_the_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # was '/work/main/modules_xml: unknown module 'lnk350'; known: ...', naming no config
    from flexauto.cli import main

    text = (CONFIGS / "lwa4p_powerball.toml").read_text()
    bad = text.replace('sequence = "base,pb145,link350,', 'sequence = "base,pb145,lnk350,')
    assert bad != text
    (tmp_path / "profiles").symlink_to(CONFIGS / "profiles")  # its paths are relative
    path = tmp_path / "lwa4p.toml"
    path.write_text(bad)
    door = "base,pb145,link350,pb145,link350,pb115,pen"
    assert main(["discover", "--config", str(path), "--sequence", door, "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"CAN config {path}: [assembly] sequence = 'base,pb145,lnk350," in err, err
    assert "unknown module 'lnk350'; known: base, gripper, link350" in err, err
