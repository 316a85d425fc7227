"""The state a simulated CAN node of the twin keeps, and its CiA 402 state machine.

Per axis (a tool node serves several): targets, positions, velocities, torques and where it
holds; per node: the state machine (:mod:`~flexauto.backends.can.ds402`), the mode of
operation, the fault cause, the heartbeat consumer's records and the PDO mapping in use.
A controlword (SDO or PDO) moves the state machine; leaving *operation enabled* holds the
axes where they stopped, entering it clears every target. A mode 0x6502 does not list is
refused (abort 0x06090030).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import canopen
from canopen.sdo import SdoAbortedError

from flexauto.backends.can import ds402
from flexauto.backends.can.layout import BusNode
from flexauto.backends.can.od import N_PDO
from flexauto.backends.can.pdo import PdoLayout

if TYPE_CHECKING:
    from flexauto.backends.can.twin import CanTwin

__all__ = ["CW_IP_ENABLE", "SW_FOLLOWING", "DriveState"]

SW_FOLLOWING = 0x1000  # statusword bit 12: ip mode active / target followed
CW_IP_ENABLE = 0x0010  # controlword bit 4 in mode 7: enable interpolation


class DriveState:
    """A simulated node serving ``axes`` (one BusNode per axis; an identity-only node: one
    BusNode without a joint): its state and state machine (a part of
    :class:`~flexauto.backends.can.twin_drive.TwinDrive`)."""

    def __init__(self, axes: Sequence[BusNode], local: canopen.LocalNode, twin: CanTwin) -> None:
        self.axes = tuple(axes)
        self.node, self.local, self.twin = self.axes[0], local, twin
        n = len(self.axes)
        self.state = ds402.State.NOT_READY_TO_SWITCH_ON
        self.cw_prev = 0
        self.mode = 0
        self.torque_cmd = [0] * n  # [per mille]
        self.position_cmd: int | None = None  # [ticks] (single-axis drives)
        self.offset_cmd = 0  # [per mille]
        self.q = [0.0] * n
        self.qd = [0.0] * n
        self.tau = [0.0] * n
        self.hold_q: list[float | None] = [None] * n
        self.fault = False  # a fault cause is present (a reset cannot clear FAULT)
        self.fault_code = 0
        self.alive = True
        self.deaf = False  # hears nothing (a node cut off the bus)
        self.heartbeat_on = True
        self.heartbeat_ms = twin.config.heartbeat_ms
        self._last_hb = -1.0
        self._dirty = True
        profile = self.node.profile
        self.n_rpdo = profile.n_rpdo if profile else N_PDO
        self.n_tpdo = profile.n_tpdo if profile else N_PDO
        self.modes = profile.modes if profile else (8, 10)
        self.comm_loss_default = profile.comm_loss if profile else "fault"
        self._pdo_objects = (
            range(0x1400, 0x1400 + self.n_rpdo),
            range(0x1600, 0x1600 + self.n_rpdo),
            range(0x1800, 0x1800 + self.n_tpdo),
            range(0x1A00, 0x1A00 + self.n_tpdo),
        )
        self.setpoint: float | None = None  # [rad] latest position setpoint (modes 7, 8)
        self._setpoint_prev: float | None = None
        self._ip: tuple[float, float, float, float] | None = None  # from, to, t0, period
        self.integral = [0.0] * n
        self.consumer: dict[int, float] = {}  # producer node id -> timeout [s] (0x1016)
        self.seen: dict[int, float] = {}  # producer node id -> time of its last heartbeat
        self.comm_lost = False
        self.comm_loss_t: float | None = None  # twin time the master was lost
        self.tpdo: list[tuple[int, PdoLayout, int]] = []  # (cob id, layout, transmission)
        self.rpdo: list[tuple[int, PdoLayout]] = []
        self._sync_count = 0

    def set_fault(self, code: int, *, persistent: bool = False) -> None:
        """Enter FAULT and send an EMCY with error ``code``.

        Args:
            code: EMCY error code.
            persistent: The cause stays (a reset leaves the drive in FAULT) until
                :meth:`clear_cause`; else it is gone once the fault is latched.
        """
        if not self.node.is_drive:
            return
        self.fault, self.fault_code = True, code
        self._set_state(ds402.drive_transition(self.state, self.cw_prev, fault=True))
        self.fault = persistent
        if self.alive:
            self.local.emcy.send(code, 0x01)

    def clear_cause(self) -> None:
        """The fault's cause is gone: a fault reset now clears FAULT."""
        self.fault = False

    def _set_state(self, new: ds402.State) -> None:
        if new is not ds402.State.OPERATION_ENABLED and self.state is ds402.State.OPERATION_ENABLED:
            self.hold_q = list(self.q)  # quick stop / brake: hold where the drive stopped
        if new is ds402.State.OPERATION_ENABLED and self.state is not new:
            self.hold_q = [None] * len(self.axes)
            self.position_cmd = None
            self.setpoint = self._setpoint_prev = self._ip = None
            self.integral = [0.0] * len(self.axes)
        self.state = new

    def controlword(self, cw: int) -> None:
        """Apply a received controlword (SDO or PDO)."""
        if not self.node.is_drive:
            return
        self._set_state(ds402.drive_transition(self.state, cw, self.cw_prev, fault=self.fault))
        self.cw_prev = cw

    def statusword(self) -> int:
        """The statusword now (bit 12: the target / interpolation is followed)."""
        sw = ds402.statusword(self.state)
        if self.state is ds402.State.OPERATION_ENABLED and self.following():
            sw |= SW_FOLLOWING
        return sw

    def following(self) -> bool:
        """Whether the drive follows its cyclic target (mode 7 also needs bit 4)."""
        if self.mode == ds402.MODE_IP:
            return bool(self.cw_prev & CW_IP_ENABLE)
        return self.mode in (ds402.MODE_CSP, ds402.MODE_CST)

    def set_mode(self, mode: int) -> None:
        """Mode of operation (0x6060); one 0x6502 does not list is refused (0x06090030)."""
        if mode and mode not in self.modes and self.node.is_drive:
            raise SdoAbortedError(0x06090030)
        if mode != self.mode:
            self.setpoint = self._setpoint_prev = self._ip = None
        self.mode = mode
