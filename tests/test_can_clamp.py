"""Clamping cannot be bypassed: out-of-range commands, read back from the frames on the bus."""

from __future__ import annotations

from collections.abc import Iterator

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_can_twin import config, q_start

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.backends.can import CanPlant, make_can_plant
from flexauto.backends.can.clamp import clamp_position_target, clamp_torque
from flexauto.backends.can.pdo import RPDO_POSITION, RPDO_TORQUE
from flexauto.backends.mujoco_plant import MujocoPlant, PlantOptions
from flexauto.errors import BackendError

DOOR = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")
N = len(DOOR.joints)
huge = st.floats(-1e7, 1e7, allow_nan=False) | st.sampled_from([np.inf, -np.inf, np.nan])


@pytest.fixture(scope="module")
def sniffed() -> Iterator[tuple[CanPlant, can.BusABC]]:
    cfg = config()
    sniffer = can.Bus(interface="virtual", channel=cfg.channel, receive_own_messages=False)
    plant = MujocoPlant(build_mjmodel(DOOR), DOOR, q0=q_start(DOOR))
    with make_can_plant(DOOR, cfg, twin_plant=plant, in_process=False) as p:
        yield p, sniffer
    sniffer.shutdown()


def _rpdos(bus: can.BusABC) -> dict[int, bytes]:
    out = {}
    while (m := bus.recv(0.0)) is not None:
        if 0x201 <= m.arbitration_id <= 0x27F:
            out[m.arbitration_id - 0x200] = bytes(m.data)
    return out


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(st.lists(huge, min_size=N, max_size=N))
def test_torque_frames_never_exceed_the_limits(
    sniffed: tuple[CanPlant, can.BusABC], tau: list[float]
) -> None:
    plant, sniffer = sniffed
    _rpdos(sniffer)
    plant.apply(tau)
    plant.advance()
    frames = _rpdos(sniffer)
    assert set(frames) == {d.node_id for d in plant.drives}
    for d in plant.drives:
        _, permille = RPDO_TORQUE.unpack(frames[d.node_id])
        assert d.units is not None and d.limits is not None
        assert abs(d.units.permille_to_torque(permille)) <= d.limits.torque + d.units.torque_unit
        assert abs(permille) <= 1000  # 0x6072 max torque: the peak is the rated torque here


@given(
    st.lists(huge, min_size=3, max_size=3),
    st.lists(st.floats(-5, 5), min_size=3, max_size=3),
    st.lists(st.floats(-5, 5), min_size=3, max_size=3),
)
def test_no_torque_pushes_past_a_position_or_velocity_limit(tau, q, qd) -> None:  # type: ignore[no-untyped-def]
    lo, hi, v, t = -np.ones(3), np.ones(3), np.full(3, 2.0), np.full(3, 10.0)
    out = clamp_torque(tau, q, qd, lo, hi, v, t)
    assert np.all(np.abs(out) <= t) and not np.any(np.isnan(out))
    q, qd = np.array(q), np.array(qd)
    assert np.all(out[(q >= hi) | (qd >= v)] <= 0.0)
    assert np.all(out[(q <= lo) | (qd <= -v)] >= 0.0)


@given(st.lists(huge, min_size=3, max_size=3), st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_position_targets_stay_in_range_and_rate(target, prev) -> None:  # type: ignore[no-untyped-def]
    lo, hi, v = -np.ones(3), np.ones(3), np.full(3, 1.0)
    out = clamp_position_target(target, prev, lo, hi, v, 0.002)
    assert np.all(out >= lo) and np.all(out <= hi)
    assert np.all(np.abs(out - np.array(prev)) <= 0.002 + 1e-12)


def test_position_mode_frames_are_clamped_and_hold_the_pose() -> None:
    cfg = config(mode="position")
    with pytest.raises(BackendError, match="exceeds the 80 % limit"):
        make_can_plant(DOOR, cfg)  # 8-byte receive PDOs: 83.8 % at 500 Hz
    cfg = cfg.with_(rate=400.0)
    sniffer = can.Bus(interface="virtual", channel=cfg.channel, receive_own_messages=False)
    twin = MujocoPlant(
        build_mjmodel(DOOR), DOOR, PlantOptions(control_period=0.0025), q0=q_start(DOOR)
    )
    try:
        with make_can_plant(DOOR, cfg, twin_plant=twin, in_process=False) as plant:
            q0 = plant.read().q
            plant.set_position_target(np.full(N, 100.0))  # far outside every limit
            for _ in range(3):
                plant.apply(np.zeros(N))
                plant.advance()
            frames = _rpdos(sniffer)
            for d in plant.drives:
                assert d.units is not None and d.limits is not None and d.joint_index is not None
                _, ticks, _ = RPDO_POSITION.unpack(frames[d.node_id])
                target = d.units.ticks_to_position(ticks)
                assert target <= d.limits.upper + d.units.position_unit
                step = d.limits.velocity * cfg.period * 3 + 3 * d.units.position_unit
                assert abs(target - q0[d.joint_index]) <= step
            plant.set_position_target(q0)
            for _ in range(200):
                plant.apply(np.zeros(N))
                plant.advance()
            assert np.max(np.abs(plant.read().q - q0)[:6]) < 0.02
    finally:
        sniffer.shutdown()
