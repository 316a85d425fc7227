"""Bus-load budget: frame lengths with worst-case stuffing and the 80 % refusal."""

from __future__ import annotations

import pytest

from flexauto.backends.can.busload import BusLoad, check_busload, frame_bits
from flexauto.errors import BackendError


def test_frame_bits_by_hand() -> None:
    # 47 + 8n bits plus floor((33 + 8n) / 4) stuff bits
    assert frame_bits(0) == 47 + 8  # SYNC: 55
    assert frame_bits(4) == 47 + 32 + 16  # 95
    assert frame_bits(8) == 47 + 64 + 24  # 135
    with pytest.raises(BackendError, match=r"0\.\.8"):
        frame_bits(9)


def test_six_axes_at_500_hz_hand_computation() -> None:
    load = BusLoad.of(6, [4], [8], 500.0, 500_000)
    hand = 55 + 6 * (95 + 135)
    assert hand == 1435
    assert load.bits_per_cycle == hand
    assert load.bits_per_second == pytest.approx(717_500.0)
    with pytest.raises(BackendError) as err:
        check_busload(load)
    msg = str(err.value)
    assert "143.5 %" in msg and "1435 bit/cycle" in msg and "717.5 kbit/s" in msg
    assert "1000 kbit/s" in msg  # a higher bitrate that fits
    assert "rate of at most 278 Hz" in msg  # 0.8 * 500000 / 1435
    assert "2 buses" in msg


def test_six_axes_at_500_hz_fit_a_1_mbit_bus() -> None:
    load = check_busload(BusLoad.of(6, [4], [8], 500.0, 1_000_000))
    assert load.load == pytest.approx(0.7175)
    assert load.to_dict()["bits_per_cycle"] == 1435


def test_an_extra_velocity_pdo_is_refused_and_fewer_objects_suggested() -> None:
    load = BusLoad.of(6, [4], [8, 4], 500.0, 1_000_000)
    assert load.bits_per_cycle == 55 + 6 * (95 + 135 + 95)
    with pytest.raises(BackendError, match="fewer mapped objects"):
        check_busload(load)


def test_max_rate_and_axes() -> None:
    load = BusLoad.of(6, [4], [8], 500.0, 1_000_000)
    assert load.max_axes() == 6
    assert load.max_rate() == pytest.approx(0.8e6 / 1435)
    with pytest.raises(BackendError, match="positive"):
        BusLoad.of(6, [4], [8], 0.0, 1_000_000)


def test_a_tool_node_beside_six_axes_fits_only_with_6_byte_transmit_pdos() -> None:
    per_finger = BusLoad.of(8, [4], [8], 500.0, 1_000_000)  # fingers as two more axes
    assert per_finger.bits_per_cycle == 55 + 8 * 230
    with pytest.raises(BackendError):
        check_busload(per_finger)
    tool = (6, 6)  # one tool node: both fingers in one 6-byte PDO each way
    with pytest.raises(BackendError, match="torque_actual = false"):
        check_busload(BusLoad.of(6, [4], [8], 500.0, 1_000_000, tool))  # 83.25 %
    load = check_busload(BusLoad.of(6, [4], [6], 500.0, 1_000_000, tool))
    assert load.bits_per_cycle == 55 + 6 * (95 + 115) + 2 * 115  # 1545
    assert load.load == pytest.approx(0.7725)
    assert "2 tool-node frames" in load.summary()
