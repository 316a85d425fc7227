"""The CiA 402 state machine, exhaustively: every statusword, controlword and state."""

from __future__ import annotations

import pytest

from flexauto.backends.can import ds402
from flexauto.backends.can.ds402 import Command, State

DRIVE_STATES = [s for s in State if s is not State.UNKNOWN]


def test_every_statusword_decodes_to_at_most_one_state() -> None:
    counts = dict.fromkeys(State, 0)
    for sw in range(1 << 16):
        matches = [s for s in DRIVE_STATES if sw & s.value[0] == s.value[1]]
        assert len(matches) <= 1, hex(sw)
        state = ds402.decode_statusword(sw)
        assert state is (matches[0] if matches else State.UNKNOWN)
        counts[state] += 1
    assert all(counts[s] > 0 for s in State)


@pytest.mark.parametrize("state", DRIVE_STATES)
def test_statusword_round_trips(state: State) -> None:
    for tr in (False, True):
        for warn in (False, True):
            sw = ds402.statusword(state, target_reached=tr, warning=warn)
            assert ds402.decode_statusword(sw) is state
    fault = ds402.statusword(state) & ds402.SW_FAULT
    assert bool(fault) is (state in (State.FAULT, State.FAULT_REACTION_ACTIVE))


def test_standard_controlwords_decode() -> None:
    assert ds402.decode_command(ds402.CW_SHUTDOWN) is Command.SHUTDOWN
    assert ds402.decode_command(ds402.CW_SWITCH_ON) is Command.SWITCH_ON
    assert ds402.decode_command(ds402.CW_ENABLE_OPERATION) is Command.ENABLE_OPERATION
    assert ds402.decode_command(ds402.CW_DISABLE_VOLTAGE) is Command.DISABLE_VOLTAGE
    assert ds402.decode_command(ds402.CW_QUICK_STOP) is Command.QUICK_STOP
    assert ds402.decode_command(ds402.CW_FAULT_RESET) is Command.FAULT_RESET
    assert ds402.decode_command(ds402.CW_FAULT_RESET, ds402.CW_FAULT_RESET) is Command.NONE


def test_every_controlword_decodes_to_one_command() -> None:
    for cw in range(1 << 16):
        cmd = ds402.decode_command(cw)
        if cmd not in (Command.NONE, Command.FAULT_RESET):
            mask, pattern = cmd.value
            assert cw & mask == pattern


@pytest.mark.parametrize("state", DRIVE_STATES)
def test_master_sequence_reaches_operation_enabled_from_every_state(state: State) -> None:
    cw_prev = 0
    for _ in range(6):
        if state is State.OPERATION_ENABLED:
            break
        cw = ds402.next_controlword(state, cw_prev)
        state = ds402.drive_transition(state, cw if cw is not None else cw_prev, cw_prev)
        cw_prev = cw if cw is not None else cw_prev
    assert state is State.OPERATION_ENABLED


def test_shutdown_switch_on_enable_sequence() -> None:
    s = ds402.drive_transition(State.NOT_READY_TO_SWITCH_ON, 0)
    assert s is State.SWITCH_ON_DISABLED
    seq = []
    while s is not State.OPERATION_ENABLED:
        cw = ds402.next_controlword(s)
        assert cw is not None
        seq.append(cw)
        s = ds402.drive_transition(s, cw)
    assert seq == [ds402.CW_SHUTDOWN, ds402.CW_SWITCH_ON, ds402.CW_ENABLE_OPERATION]


@pytest.mark.parametrize("state", DRIVE_STATES)
def test_every_state_by_every_controlword(state: State) -> None:
    for cw in range(256):
        for prev in (0, 0x80):
            new = ds402.drive_transition(state, cw, prev)
            assert new is not State.UNKNOWN
            assert ds402.drive_transition(state, cw, prev, fault=True) is State.FAULT
            if new is not state and state not in (
                State.NOT_READY_TO_SWITCH_ON,
                State.FAULT_REACTION_ACTIVE,
            ):
                assert ds402.decode_command(cw, prev) is not Command.NONE


def test_quick_stop_and_fault_reset() -> None:
    s = ds402.drive_transition(State.OPERATION_ENABLED, ds402.CW_QUICK_STOP)
    assert s is State.QUICK_STOP_ACTIVE
    assert ds402.drive_transition(s, ds402.CW_ENABLE_OPERATION) is State.OPERATION_ENABLED
    # fault reset needs a rising edge; with the fault still present the drive stays in FAULT
    assert ds402.next_controlword(State.FAULT) == ds402.CW_FAULT_RESET
    assert ds402.next_controlword(State.FAULT, ds402.CW_FAULT_RESET) == 0
    assert ds402.drive_transition(State.FAULT, ds402.CW_FAULT_RESET, 0, fault=True) is State.FAULT
    s = ds402.drive_transition(State.FAULT, ds402.CW_FAULT_RESET, 0)
    assert s is State.SWITCH_ON_DISABLED
    assert ds402.next_controlword(State.OPERATION_ENABLED) is None
    with pytest.raises(ValueError):
        ds402.statusword(State.UNKNOWN)
