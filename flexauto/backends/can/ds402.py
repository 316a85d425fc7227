"""The CiA 402 drive state machine as pure functions (master and drive side).

The master decodes the statusword (0x6041) into a :class:`State` and picks the next
controlword (0x6040) on the way to *operation enabled*; the CAN twin's drives apply a
controlword to their state with :func:`drive_transition`. Both sides use the bit patterns
of CiA 402 (IEC 61800-7-201), transitions numbered as there.
"""

from __future__ import annotations

from enum import Enum

__all__ = [
    "CW_DISABLE_VOLTAGE",
    "CW_ENABLE_OPERATION",
    "CW_FAULT_RESET",
    "CW_QUICK_STOP",
    "CW_SHUTDOWN",
    "CW_SWITCH_ON",
    "MODE_CSP",
    "MODE_CST",
    "MODE_IP",
    "SW_FAULT",
    "Command",
    "State",
    "decode_command",
    "decode_statusword",
    "drive_transition",
    "next_controlword",
    "statusword",
]

MODE_CSP = 8  # cyclic synchronous position (0x6060)
MODE_CST = 10  # cyclic synchronous torque
MODE_IP = 7  # interpolated position (setpoints in 0x60C1:1)

CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_FAULT_RESET = 0x0080

SW_FAULT = 0x0008
SW_VOLTAGE_ENABLED = 0x0010
SW_REMOTE = 0x0200


class State(Enum):
    """Drive states; the value is ``(mask, pattern)`` of the statusword."""

    NOT_READY_TO_SWITCH_ON = (0x4F, 0x00)
    SWITCH_ON_DISABLED = (0x4F, 0x40)
    READY_TO_SWITCH_ON = (0x6F, 0x21)
    SWITCHED_ON = (0x6F, 0x23)
    OPERATION_ENABLED = (0x6F, 0x27)
    QUICK_STOP_ACTIVE = (0x6F, 0x07)
    FAULT_REACTION_ACTIVE = (0x4F, 0x0F)
    FAULT = (0x4F, 0x08)
    UNKNOWN = (0x00, 0xFFFF)

    def __repr__(self) -> str:
        return f"State.{self.name}"


class Command(Enum):
    """Device control commands; the value is ``(mask, pattern)`` of the controlword."""

    SHUTDOWN = (0x87, 0x06)
    SWITCH_ON = (0x8F, 0x07)  # also "disable operation"
    ENABLE_OPERATION = (0x8F, 0x0F)
    DISABLE_VOLTAGE = (0x82, 0x00)
    QUICK_STOP = (0x86, 0x02)
    FAULT_RESET = (0x80, 0x80)
    NONE = (0x00, 0xFFFF)


_DECODE_ORDER = tuple(s for s in State if s is not State.UNKNOWN)


def decode_statusword(sw: int) -> State:
    """The state a statusword reports (``UNKNOWN`` for patterns CiA 402 leaves undefined)."""
    for state in _DECODE_ORDER:
        mask, pattern = state.value
        if sw & mask == pattern:
            return state
    return State.UNKNOWN


def decode_command(cw: int, previous: int = 0) -> Command:
    """The command a controlword gives; fault reset needs a rising edge of bit 7."""
    if cw & 0x80:
        return Command.FAULT_RESET if not previous & 0x80 else Command.NONE
    for cmd in (
        Command.DISABLE_VOLTAGE,
        Command.QUICK_STOP,
        Command.SHUTDOWN,
        Command.SWITCH_ON,
        Command.ENABLE_OPERATION,
    ):
        mask, pattern = cmd.value
        if cw & mask == pattern:
            return cmd
    return Command.NONE


def statusword(state: State, *, target_reached: bool = False, warning: bool = False) -> int:
    """The statusword a drive in ``state`` sends (remote bit set)."""
    if state is State.UNKNOWN:
        raise ValueError("a drive is never in state UNKNOWN")
    sw = state.value[1] | SW_REMOTE
    if state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED):
        sw |= SW_VOLTAGE_ENABLED
    if state is State.QUICK_STOP_ACTIVE:
        sw |= SW_VOLTAGE_ENABLED
    if target_reached:
        sw |= 0x0400
    if warning:
        sw |= 0x0080
    return sw


_TRANSITIONS: dict[tuple[State, Command], State] = {
    (State.SWITCH_ON_DISABLED, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,  # 2
    (State.READY_TO_SWITCH_ON, Command.SWITCH_ON): State.SWITCHED_ON,  # 3
    # 3 + 4: "enable operation" from READY TO SWITCH ON (bits 0..3 set) switches on and
    # enables at once, as drives do (canopen's BaseNode402 relies on it)
    (State.READY_TO_SWITCH_ON, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,
    (State.SWITCHED_ON, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,  # 4
    (State.OPERATION_ENABLED, Command.SWITCH_ON): State.SWITCHED_ON,  # 5
    (State.SWITCHED_ON, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,  # 6
    (State.READY_TO_SWITCH_ON, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,  # 7
    (State.READY_TO_SWITCH_ON, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 7
    (State.OPERATION_ENABLED, Command.SHUTDOWN): State.READY_TO_SWITCH_ON,  # 8
    (State.OPERATION_ENABLED, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 9
    (State.SWITCHED_ON, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 10
    (State.SWITCHED_ON, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,  # 10
    (State.OPERATION_ENABLED, Command.QUICK_STOP): State.QUICK_STOP_ACTIVE,  # 11
    (State.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 12
    (State.QUICK_STOP_ACTIVE, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,  # 16
    (State.FAULT, Command.FAULT_RESET): State.SWITCH_ON_DISABLED,  # 15
}


def drive_transition(state: State, cw: int, previous: int = 0, *, fault: bool = False) -> State:
    """The drive's state after it receives controlword ``cw`` (previous one ``previous``).

    Args:
        state: Current state.
        cw: Received controlword.
        previous: The controlword before (fault reset acts on the rising edge of bit 7).
        fault: Whether a fault is present; it wins over any command (transitions 13, 14),
            and a fault reset does not leave FAULT while the cause persists.
    """
    if fault:
        return State.FAULT
    if state is State.NOT_READY_TO_SWITCH_ON:
        return State.SWITCH_ON_DISABLED  # transition 1, self-test done
    if state is State.FAULT_REACTION_ACTIVE:
        return State.FAULT  # transition 14
    return _TRANSITIONS.get((state, decode_command(cw, previous)), state)


def next_controlword(state: State, previous: int = 0) -> int | None:
    """The controlword that moves a drive in ``state`` one step towards OPERATION ENABLED.

    Returns ``None`` where only waiting helps (not ready, fault reaction) or where the drive
    is already enabled. From FAULT the reset needs bit 7 low first: after a controlword with
    bit 7 set, this returns one with it cleared.
    """
    if state is State.FAULT:
        return CW_DISABLE_VOLTAGE if previous & 0x80 else CW_FAULT_RESET
    return {
        State.SWITCH_ON_DISABLED: CW_SHUTDOWN,
        State.READY_TO_SWITCH_ON: CW_SWITCH_ON,
        State.SWITCHED_ON: CW_ENABLE_OPERATION,
        State.QUICK_STOP_ACTIVE: CW_DISABLE_VOLTAGE,
    }.get(state)
