"""Unit conversions of the CAN backend: ticks, per mille, saturation, round trips."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can.units import INT16, INT32, AxisUnits

PB = AxisUnits.schunk_revolute(75.504)


def test_schunk_ticks_are_one_thousandth_degree() -> None:
    assert PB.position_to_ticks(math.radians(1.0)) == 1000
    assert PB.velocity_to_ticks(math.radians(-2.5)) == -2500
    assert PB.torque_to_permille(75.504) == 1000
    assert PB.rated_torque_od == 75504
    assert math.isclose(PB.ticks_to_position(170_000), math.radians(170.0))


@given(st.floats(-math.pi, math.pi))
def test_position_round_trip_within_half_a_tick(q: float) -> None:
    assert abs(PB.ticks_to_position(PB.position_to_ticks(q)) - q) <= PB.position_unit / 2 + 1e-15


@given(st.floats(-10.0, 10.0))
def test_velocity_round_trip_within_half_a_tick(qd: float) -> None:
    back = PB.ticks_to_velocity(PB.velocity_to_ticks(qd))
    assert abs(back - qd) <= PB.velocity_unit / 2 + 1e-15


@given(st.floats(-2000.0, 2000.0))
def test_torque_round_trip_within_half_a_permille(tau: float) -> None:
    back = PB.permille_to_torque(PB.torque_to_permille(tau))
    assert abs(back - tau) <= PB.torque_unit / 2 + 1e-12


@given(st.integers(INT32[0], INT32[1]))
def test_ticks_round_trip_exactly(ticks: int) -> None:
    assert PB.position_to_ticks(PB.ticks_to_position(ticks)) == ticks


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_conversions_saturate_and_never_wrap(x: float) -> None:
    assert INT16[0] <= PB.torque_to_permille(x) <= INT16[1]
    assert INT32[0] <= PB.position_to_ticks(x) <= INT32[1]
    if x > 1e9:
        assert PB.torque_to_permille(x) == INT16[1]


def test_units_from_module_data() -> None:
    a = Assembly.from_string("base,pb145,link350,pb115,gripper")
    by_module = {}
    for info in a.joints:
        m = a.modules[info.module_index]
        axis = [j.name for j in m.joints].index(info.joint.name)
        by_module[info.name] = AxisUnits.for_joint(info.joint, m.identity, axis)
    assert by_module["m1_j1"].rated_torque == pytest.approx(75.504)
    assert by_module["m3_j2"].rated_torque == pytest.approx(40.0)
    assert by_module["m1_j1"].position_unit == pytest.approx(math.radians(0.001))
    finger = by_module["m4_finger_l"]
    assert finger.kind == "prismatic" and finger.position_unit == pytest.approx(1e-6)
    assert "deg" in repr(by_module["m1_j1"]) and "N)" in repr(finger)


def test_units_must_be_positive() -> None:
    with pytest.raises(ValueError, match="positive"):
        AxisUnits("revolute", 0.0, 1.0, 1.0)


def test_a_drive_without_a_torque_limit_has_no_rated_torque() -> None:
    # timor module data may give no peak torque (inf, e.g. the geometric-primitive J1): the
    # twin then failed building 0x6076 (OverflowError: an internal error, exit 1)
    from dataclasses import replace

    from flexauto.errors import BackendError

    m = Assembly.from_string("base,pb145,link350,pb115,gripper").modules[4]
    finger = replace(m.joints[0], peak_torque=math.inf)
    unrated = replace(m.identity, rated_torque=())
    assert AxisUnits.for_joint(finger, m.identity, 0).rated_torque == 40.0  # rated given
    assert AxisUnits.for_joint(m.joints[0], unrated, 0).rated_torque == 40.0  # the peak
    with pytest.raises(BackendError, match=r"joint 'finger_l': the CAN drive needs a rated "
                       r"torque, and the module data give inf"):  # fmt: skip
        AxisUnits.for_joint(finger, unrated, 0)
