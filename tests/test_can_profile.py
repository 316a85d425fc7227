"""Drive profiles from the vendors' EDS/DCF: what the file says, what the master uses of it,
what the twin built from it refuses, and the arm discovered from CiA 301 identities."""

from __future__ import annotations

import hashlib
import uuid
from pathlib import Path

import numpy as np
import pytest
from canopen.sdo import SdoAbortedError
from test_can_twin import twin_plant

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can import CanConfig, ds402, make_can_plant
from flexauto.backends.can.discovery import AssemblyMismatch
from flexauto.backends.can.layout import best_mode, bus_layout
from flexauto.backends.can.objects import check_objects
from flexauto.backends.can.profile import DriveProfile, load_profiles, modes_from_bits
from flexauto.errors import BackendError

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
DOOR = "base,pb145,link350,pb145,link350,pb115,pen"
POWERBALL = CONFIGS / "lwa4p_powerball.toml"
ELMO = CONFIGS / "lwa4p_elmo.toml"


def cfg(path: Path = POWERBALL, **kw: object) -> CanConfig:
    return CanConfig.load(path).with_(channel=f"prof-{uuid.uuid4().hex[:8]}", **kw)


def test_shipped_device_files_are_the_vendors_files(shared_data: Path) -> None:
    for name in ("Schunk_0_63.dcf", "Elmo.dcf"):
        ours = (CONFIGS / "devices" / name).read_bytes()
        theirs = (shared_data / "canopen_devices" / name).read_bytes()
        assert hashlib.sha256(ours).digest() == hashlib.sha256(theirs).digest()


def test_powerball_profile_is_what_schunks_dcf_says() -> None:
    p = DriveProfile.load(CONFIGS / "profiles" / "powerball.toml")
    assert p.supported_bits == 0x62 and p.modes == (2, 6, 7)  # velocity, homing, ip
    assert (p.n_rpdo, p.n_tpdo) == (2, 4)
    assert not p.has(0x1402) and not p.has(0x6071) and not p.has(0x6007)
    assert p.has(0x60C1, 1) and p.has(0x1016, 1)
    assert p.position_unit == pytest.approx(np.deg2rad(0.001))
    assert "Schunk_0_63.dcf" in repr(p)


def test_elmo_profile_declares_the_modes_its_eds_leaves_blank() -> None:
    p = DriveProfile.load(CONFIGS / "profiles" / "elmo_gold.toml")
    assert {7, 8, 10} <= set(p.modes) and (p.n_rpdo, p.n_tpdo) == (4, 4)
    assert p.gear == 160 and p.has(0x6007) and p.has(0x6071)


def test_modes_from_bits() -> None:
    assert modes_from_bits(0x63) == (1, 2, 6, 7)
    assert modes_from_bits(1 << 9) == (10,)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ('file = "nope.dcf"', "does not exist"),
        ('file = "../devices/Schunk_0_63.dcf"\ncolour = "red"', "unknown key(s) ['colour']"),
        ('file = "../devices/Elmo.dcf"', "0x6502 (supported drive modes) without a value"),
        ('file = "../devices/Schunk_0_63.dcf"\nsupported_modes = [5]', "not CiA 402 modes"),
        ('file = "../devices/Schunk_0_63.dcf"\ngear = 0', "gear = 0: out of range; accepted (0,"),
        ('file = "../devices/Schunk_0_63.dcf"\ngear = "160"', "gear = '160': expected a number"),
        ('file = "../devices/Schunk_0_63.dcf"\nposition_unit_deg = [1]', "_deg = [1]: expected"),
        ('file = "../devices/Schunk_0_63.dcf"\ngear = nan', "gear = nan: out of range"),
        ('file = "../devices/Schunk_0_63.dcf"\nsupported_modes = 7', "expected a list of CiA 402"),
        ('file = "../devices/Schunk_0_63.dcf"\nsupported_modes = ["7"]', "supported_modes = ['7']"),
        ('file = "../devices/Schunk_0_63.dcf"\ncomm_loss = "panic"', "comm_loss 'panic'"),
        ('file = "../README.md"', "canopen cannot read"),
    ],
)
def test_bad_profiles_are_refused_by_name(tmp_path: Path, text: str, words: str) -> None:
    folder = tmp_path / "profiles"
    folder.mkdir()
    (tmp_path / "devices").symlink_to(CONFIGS / "devices")
    (tmp_path / "README.md").write_text("# not an EDS\n")
    path = folder / "bad.toml"
    path.write_text("[profile]\n" + text + "\n")
    with pytest.raises(BackendError, match="drive profile") as err:
        DriveProfile.load(path)
    assert words in str(err.value)


def test_mode_choice_is_the_best_every_drive_supports() -> None:
    door = Assembly.from_string(DOOR)
    pb = bus_layout(door, (3, 4, 5, 6, 7, 8), load_profiles(cfg().profiles))
    assert best_mode(pb) == 7  # PowerBalls: interpolated position only
    elmo = bus_layout(door, range(1, 7), load_profiles(cfg(ELMO).profiles))
    assert best_mode(elmo) == 10
    assert best_mode(elmo, {1: (7, 8)}) == 8  # one drive reports less
    with pytest.raises(BackendError, match="no cyclic mode"):
        best_mode(elmo, {1: (1, 2)})


def test_layout_of_a_real_lwa4p_has_no_node_in_passive_modules() -> None:
    door = Assembly.from_string(DOOR)
    nodes = bus_layout(door, (3, 4, 5, 6, 7, 8), load_profiles(cfg().profiles))
    assert [n.node_id for n in nodes] == [3, 4, 5, 6, 7, 8]
    assert {n.module for n in nodes} == {"pb145", "pb115"} and all(n.is_drive for n in nodes)
    with pytest.raises(BackendError, match="has drives but no drive profile"):
        bus_layout(door, (), {"pb145": load_profiles(cfg().profiles)["pb145"]})


def test_required_objects_per_mode_and_optional_ones_said_once() -> None:
    pb = DriveProfile.load(CONFIGS / "profiles" / "powerball.toml")
    plan = check_objects(pb.od, 3, "Schunk_0_63.dcf", 7)
    assert plan.has_skipped(0x6007) and plan.has_skipped(0x6076) and not plan.has_skipped(0x1016)
    with pytest.raises(BackendError) as err:
        check_objects(pb.od, 3, "Schunk_0_63.dcf", 10)
    assert "node 3" in str(err.value) and "0x6071" in str(err.value)
    assert "Schunk_0_63.dcf" in str(err.value) and "no drive was enabled" in str(err.value)


def test_powerball_twin_runs_in_mode_7_and_discovery_reads_cia301_only() -> None:
    door = Assembly.from_string(DOOR)
    with make_can_plant(door, cfg(), twin_plant=twin_plant(door)) as plant:
        twin = plant.twin
        assert twin is not None
        assert plant.mode == 7 and plant.position_mode
        assert [name for name, _ in plant.discovered] == list(door.names)
        assert dict(plant.discovered)["base"] == () and dict(plant.discovered)["pen"] == ()
        asked = {index for _, index, _ in twin.sdo_requests}
        assert not asked & {0x2000, 0x2001, 0x2002, 0x2003}  # SCHUNK's own objects
        assert not asked & {0x6071, 0x6072, 0x6076, 0x607F, 0x1402, 0x1403}
        skipped = plant.skipped
        assert len([s for s in skipped if "0x6007" in s]) == 1  # said once, for all nodes
        assert set(twin.states().values()) == {ds402.State.OPERATION_ENABLED}
        q0 = plant.read().q.copy()
        target = q0.copy()
        target[1] += 0.05
        for _ in range(250):
            plant.follow_reference(target)
            plant.apply(np.zeros(len(q0)))
            plant.advance()
        assert abs(plant.true_state().q[1] - target[1]) < 2e-3  # the drive's loop followed
        info = plant.info()
        assert info["drive_mode"] == 7 and "streamed" in str(info["control"])


def test_a_required_object_missing_from_the_dictionary_is_refused(tmp_path: Path) -> None:
    text = (CONFIGS / "devices" / "Schunk_0_63.dcf").read_text(encoding="latin-1")
    start = text.index("[60C1]")
    end = text.index("[60C2]")
    (tmp_path / "devices").mkdir()
    (tmp_path / "devices" / "no_ip.dcf").write_text(text[:start] + text[end:])
    (tmp_path / "profiles").mkdir()
    (tmp_path / "profiles" / "pb.toml").write_text(
        '[profile]\nfile = "../devices/no_ip.dcf"\nsupported_modes = [7]\n'
    )
    body = POWERBALL.read_text().replace("profiles/powerball.toml", "profiles/pb.toml")
    (tmp_path / "can.toml").write_text(body)
    door = Assembly.from_string(DOOR)
    config = CanConfig.load(tmp_path / "can.toml").with_(channel=f"p-{uuid.uuid4().hex[:6]}")
    with pytest.raises(BackendError) as err:
        make_can_plant(door, config)
    msg = str(err.value)
    assert "node 3" in msg and "0x60C1:1" in msg and "no_ip.dcf" in msg


def test_dry_run_leaves_every_drive_switch_on_disabled() -> None:
    door = Assembly.from_string(DOOR)
    plant = make_can_plant(door, cfg(), twin_plant=twin_plant(door), enable=False)
    try:
        twin = plant.twin
        assert twin is not None and not plant.enabled
        assert set(twin.states().values()) == {ds402.State.SWITCH_ON_DISABLED}
        assert all(d.cw_prev == 0 for d in twin.drives)  # no controlword was written
        assert plant.mode == 7  # read from 0x6502 all the same
    finally:
        plant.close()


def test_discovery_refuses_drives_that_are_not_the_declared_arm() -> None:
    door = Assembly.from_string(DOOR)
    other = Assembly.from_string("base,pb145,link350,pb115,link350,pb145,pen")
    with pytest.raises(AssemblyMismatch) as err:
        make_can_plant(door, cfg(), twin_assembly=other)
    text = str(err.value)  # node 5 is pb115's first axis where the plan has pb145
    assert "node 5 reports vendor 0xF1E0, product 0x17 (0x1018)" in text
    assert "axis 1 of module pb145 (position 3)" in text
    assert "report vendor 0xF1E0, product 0x15 (from module data of pb145" in text
    assert 'lwa4p_powerball.toml line 29: pb145 = "profiles/powerball.toml"' in text
    assert "that is what the drives of pb115 report" in text


def test_the_twin_refuses_what_the_device_would(tmp_path: Path) -> None:
    door = Assembly.from_string(DOOR)
    with make_can_plant(door, cfg(), twin_plant=twin_plant(door), enable=False) as plant:
        assert plant.twin is not None
        twin = plant.twin
        twin.start_thread()
        sdo = plant.remotes[3].sdo

        def code(index: int, sub: int, value: int, size: int = 4) -> int:
            with pytest.raises(SdoAbortedError) as err:
                sdo.download(index, sub, value.to_bytes(size, "little", signed=value < 0))
            return err.value.code

        assert code(0x6071, 0, 0, 2) == 0x06020000  # no target torque on a PowerBall
        sdo.download(0x1400, 1, (0x8000_0203).to_bytes(4, "little"))  # disable RPDO 1
        sdo.download(0x1600, 0, b"\x00")
        assert code(0x1600, 1, 0x1018_0120) == 0x06040041  # identity is not mappable
        assert code(0x1600, 1, 0x6071_0010) == 0x06020000  # a missing object
        assert code(0x6060, 0, 10, 1) == 0x06090030  # CST: not in 0x6502
        assert code(0x1402, 1, 0x8000_0403) == 0x06020000  # only 2 RPDOs


@pytest.mark.parametrize("text", ["", "[DeviceInfo]\nVendorName=x\n", "not an eds at all\n"])
def test_device_file_without_objects_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str
) -> None:
    # an empty DCF printed canopen's "eds file does not have a DeviceInfo section" on stderr
    # and was then reported as "leaves 0x6502 (supported drive modes) without a value"
    (tmp_path / "x.dcf").write_text(text)
    (tmp_path / "p.toml").write_text('[profile]\nfile = "x.dcf"\nsupported_modes = [7]\n')
    with pytest.raises(BackendError, match=r"x\.dcf holds no objects|cannot read .*x\.dcf"):
        DriveProfile.load(tmp_path / "p.toml")
    assert capsys.readouterr().err == ""
