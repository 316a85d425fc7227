"""CAN config, object dictionary, bus layout, PDO layouts and the speed scale."""

from __future__ import annotations

from pathlib import Path

import canopen
import numpy as np
import pytest
from test_can_twin import config, run_pd, twin_plant

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can import CanConfig, bus_layout, make_can_plant
from flexauto.backends.can.od import build_od
from flexauto.backends.can.pdo import RPDO_POSITION, RPDO_TORQUE, TPDO_STATE, PdoLayout
from flexauto.errors import BackendError

REPO = Path(__file__).resolve().parents[1]
DOOR = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")


def test_shipped_configs_load() -> None:
    twin = CanConfig.load(REPO / "configs" / "can_twin.toml")
    hw = CanConfig.load(REPO / "configs" / "can_hw.toml")
    assert twin.interface == "virtual" and hw.interface == "socketcan"
    assert hw.uses_profiles and hw.node_ids == (3, 4, 5, 6, 7, 8)  # real PowerBalls
    assert twin.rate == 500.0 and twin.period == pytest.approx(0.002)
    assert twin.node_ids == tuple(range(1, 11))
    assert "1000 kbit/s" in repr(twin)


@pytest.mark.parametrize(
    ("values", "words"),
    [
        ({"mode": "velocity"}, "mode 'velocity'"),
        ({"bitrate": 5}, "bitrate 5"),
        ({"node_ids": [1, 1]}, "distinct"),
        ({"node_ids": [0, 200]}, "1..127"),
        ({"rate": 0}, "rate 0"),
        ({"nodes": [1]}, "unknown key(s) ['nodes']"),
        ({"overrun_periods": 0.5}, "overrun_periods"),
    ],
)
def test_bad_config_values_are_named(values: dict, words: str) -> None:
    with pytest.raises(BackendError) as err:
        CanConfig.from_mapping(values, "x.toml")
    assert words in str(err.value) and "x.toml" in str(err.value)


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(BackendError, match="does not exist"):
        CanConfig.load(tmp_path / "none.toml")
    (tmp_path / "a.toml").write_text("[bus]\n")
    with pytest.raises(BackendError, match=r"no \[can\] table"):
        CanConfig.load(tmp_path / "a.toml")


def test_layout_gives_every_module_a_node_in_bus_order() -> None:
    nodes = bus_layout(DOOR)
    assert [n.module for n in nodes] == [
        "base",
        "pb145",
        "pb145",
        "link350",
        "pb145",
        "pb145",
        "link350",
        "pb115",
        "pb115",
        "pen",
    ]
    drives = [n for n in nodes if n.is_drive]
    assert [n.joint_index for n in drives] == [0, 1, 2, 3, 4, 5]
    assert all(n.brake and not n.is_tool for n in drives)
    assert nodes[1].identity.serial == nodes[2].identity.serial != nodes[4].identity.serial
    with pytest.raises(BackendError, match=r"node_ids lists 3 ids \[1, 2, 3\], but assembly"):
        bus_layout(DOOR, [1, 2, 3])
    with pytest.raises(BackendError, match=r"^can\.toml: node_ids lists 3 ids .* at least 10"):
        bus_layout(DOOR, [1, 2, 3], source="can.toml")
    grip = bus_layout(Assembly.from_string("base,pb145,link350,pb145,link350,pb115,gripper"))
    fingers = [n for n in grip if n.module == "gripper"]
    assert [(n.node_id, n.slot, n.is_tool) for n in fingers] == [(10, 0, True), (10, 1, True)]
    assert fingers[0].identity.node_axes == 2 and fingers[0].units.kind == "prismatic"  # type: ignore[union-attr]


def test_object_dictionary_holds_identity_limits_and_pdos() -> None:
    node = bus_layout(DOOR)[1]
    assert node.units is not None
    od = build_od(node.identity, rated_torque_od=node.units.rated_torque_od)
    assert isinstance(od, canopen.ObjectDictionary)
    assert od[0x1018][2].default == 21 and od[0x2000].default == 21
    assert od[0x2002].default == 2 and od[0x6076].default == 75504
    assert od[0x1400][1].default == 0x202 and od[0x1801][1].default & 0x8000_0000
    for index in (
        0x6040,
        0x6041,
        0x6060,
        0x6061,
        0x6064,
        0x606C,
        0x6071,
        0x6077,
        0x607A,
        0x60B2,
        0x1017,
        0x1600,
        0x1A00,
    ):
        assert index in od
    ident_only = build_od(bus_layout(DOOR)[0].identity)
    assert 0x1018 in ident_only and 0x6041 not in ident_only


def test_pdo_layouts() -> None:
    assert (TPDO_STATE.size, RPDO_TORQUE.size, RPDO_POSITION.size) == (8, 4, 8)
    assert TPDO_STATE.unpack(TPDO_STATE.pack(0x0237, -170_000, -1000)) == (0x237, -170000, -1000)
    assert PdoLayout.from_entries(TPDO_STATE.entries) == TPDO_STATE
    with pytest.raises(BackendError, match="8"):
        PdoLayout((0x6064, 0x606C, 0x6041))
    with pytest.raises(BackendError, match="expected 8"):
        TPDO_STATE.unpack(b"\x00")


def test_speed_scale_clamps_velocity(tmp_path: Path) -> None:
    with pytest.raises(BackendError, match="speed scale"):
        make_can_plant(DOOR, config(), speed_scale=0.0)
    with make_can_plant(DOOR, config(), twin_plant=twin_plant(DOOR), speed_scale=0.25) as p:
        assert np.allclose(p.cyclic.vmax, 0.25 * 1.2566)


def test_realtime_twin_runs_on_the_wall_clock() -> None:
    # supervision relaxed: this checks the pacing, and other processes share the 2 cores
    cfg = config(overrun_periods=100.0, missed_pdo_limit=100, heartbeat_misses=20)
    with make_can_plant(DOOR, cfg, twin_plant=twin_plant(DOOR), realtime=True) as plant:
        import time

        t0 = time.monotonic()
        run_pd(plant, DOOR, 0.3)
        elapsed = time.monotonic() - t0
        stats = plant.info()["stats"]
        assert plant.info()["mode"] == "realtime"
    assert 0.28 <= elapsed < 0.6
    assert stats["cycles"] == 150  # type: ignore[index]
    assert stats["mean_period_s"] == pytest.approx(0.002, rel=0.1)  # type: ignore[index]


def test_hardware_path_against_a_separate_twin_starts_at_quarter_speed() -> None:
    from flexauto.backends.can import make_twin

    cfg = config()
    with pytest.raises(BackendError, match="--hardware"):
        make_can_plant(DOOR, cfg, backend="can")
    twin = make_twin(DOOR, cfg, twin_plant(DOOR))
    twin.start_thread()  # stands in for real drives: answers on its own thread
    try:
        with make_can_plant(DOOR, cfg, backend="can", hardware=True) as plant:
            assert plant.realtime and plant.speed_scale == 0.25
            run_pd(plant, DOOR, 0.1)
            assert plant.twin is None
    finally:
        twin.close()
