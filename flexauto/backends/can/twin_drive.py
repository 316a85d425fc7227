"""One simulated node of the CAN twin: a CiA 402 drive axis, a tool node or an identity-only
node.

The node keeps its state machine, mode and targets as plain values, per axis where it
serves several (the gripper's tool node); SDO reads of the live objects (statusword, actual
values) are answered by a read callback, SDO writes of the controlword and mode by a write
callback, so SDO and PDO access see the same drive. Like real drives it refuses to remap a
PDO that is enabled or whose mapping count was not cleared first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import canopen
from canopen.sdo import SdoAbortedError

from flexauto.backends.base import JointState
from flexauto.backends.can import ds402
from flexauto.backends.can.layout import BusNode
from flexauto.backends.can.od import N_PDO
from flexauto.backends.can.pdo import Key, PdoLayout

if TYPE_CHECKING:
    from flexauto.backends.can.twin import CanTwin

__all__ = ["TwinDrive"]

NMT_OPERATIONAL = 5
NMT_PRE_OPERATIONAL = 127
HOLD_STIFFNESS = 40.0  # drive-internal position loop and holding: kp = 40 x peak [N m/rad]
HOLD_DAMPING = 2.0  # kd = 2 x peak [N m s/rad]
_PDO_OBJECTS = range(0x1400, 0x1A00 + N_PDO)


class TwinDrive:
    """A simulated node serving ``axes`` (one BusNode per axis; an identity-only node: one
    BusNode without a joint)."""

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
        self.fault = False
        self.alive = True
        self.heartbeat_on = True
        self.heartbeat_ms = 0
        self._last_hb = 0.0
        self._dirty = True
        self.tpdo: list[tuple[int, PdoLayout]] = []  # (cob id, layout)
        self.rpdo: list[tuple[int, PdoLayout]] = []
        local.add_read_callback(self._on_read)
        local.add_write_callback(self._on_write)
        twin.network.subscribe(0x600 + self.node.node_id, self._on_sdo_request)
        nmt = local.nmt  # heartbeats run on the twin's clock, not on timer threads
        nmt.start_heartbeat = lambda *_: None  # type: ignore[method-assign]
        nmt.stop_heartbeat = lambda *_: None  # type: ignore[method-assign]
        nmt.update_heartbeat = self._on_nmt  # type: ignore[method-assign]

    # -- lifecycle --------------------------------------------------------------------------
    def boot(self) -> None:
        """Power on: boot-up message, NMT pre-operational, drive SWITCH ON DISABLED."""
        self.local.nmt._state = NMT_PRE_OPERATIONAL
        self.twin.network.send_message(0x700 + self.node.node_id, b"\x00")
        if self.node.is_drive:
            self.state = ds402.drive_transition(self.state, 0)
            if self.twin.boot_fault:  # the condition is gone; a fault reset clears the state
                self.state = ds402.State.FAULT

    def go_silent(self) -> None:
        """Stop answering anything (a node that dropped off the bus)."""
        self.alive = False
        net = self.twin.network
        net.unsubscribe(self.local.sdo.rx_cobid, self.local.sdo.on_request)
        for cob, _ in self.rpdo:
            net.unsubscribe(cob, self._on_rpdo)
        self.rpdo = []

    def set_fault(self, code: int) -> None:
        """Enter FAULT and send an EMCY with error ``code``."""
        self.fault = True
        self._set_state(ds402.drive_transition(self.state, self.cw_prev, fault=True))
        if self.alive:
            self.local.emcy.send(code, 0x01)

    # -- NMT, SDO callbacks -------------------------------------------------------------------
    def _send_heartbeat(self) -> None:
        if self.alive and self.heartbeat_on:
            state = bytes([self.local.nmt._state])
            self.twin.network.send_message(0x700 + self.node.node_id, state)

    def _on_nmt(self) -> None:
        if self.alive and self.node.is_drive and self.local.nmt._state == NMT_OPERATIONAL:
            self._load_mapping()
        self._send_heartbeat()

    def _on_sdo_request(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.twin.cycles:
            self.twin.sdo_during_cyclic += 1  # drives answer, but PDO timing suffers

    def _value(self, key: Key) -> int | None:
        """Live value of a mapped or SDO-read object."""
        index, sub = key
        if index == 0x6041:
            return ds402.statusword(self.state)
        if index == 0x6061:
            return self.mode
        u = self.node.units
        if u is None:
            return None
        if index == 0x6064:
            return u.position_to_ticks(self.q[0])
        if index == 0x606C:
            return u.velocity_to_ticks(self.qd[0])
        if index == 0x6077:
            return u.torque_to_permille(self.tau[0])
        if index == 0x2110 and 1 <= sub <= len(self.axes):
            ax = self.axes[sub - 1].units
            assert ax is not None
            return ax.position_to_ticks(self.q[sub - 1])
        return None

    def _on_read(self, index: int, subindex: int, od: object) -> int | None:
        return self._value((index, subindex))

    def _on_write(self, index: int, subindex: int, od: object, data: bytes) -> None:
        if index == 0x6040:
            self.controlword(int.from_bytes(data, "little"))
        elif index == 0x6060:
            self.mode = int.from_bytes(data, "little", signed=True)
        elif index == 0x1017:
            self.heartbeat_ms = int.from_bytes(data, "little")
        elif index in _PDO_OBJECTS:
            self._check_remap(index, subindex, data)
            self._dirty = True

    def _check_remap(self, index: int, subindex: int, data: bytes) -> None:
        """Refuse mapping changes as drives do: entries only while sub-index 0 is 0 and the
        PDO is disabled (COB-ID bit 31 set); abort 0x06040043 otherwise."""
        mapping = 0x1600 <= index < 0x1600 + N_PDO or 0x1A00 <= index < 0x1A00 + N_PDO
        if not mapping or (subindex == 0 and data == b"\x00"):
            return
        cob = int.from_bytes(self.local.get_data(index - 0x200, 1), "little")
        count = self.local.get_data(index, 0)[0]
        if not cob & 0x8000_0000 or (subindex and count):
            self.twin.remap_refusals += 1
            raise SdoAbortedError(0x06040043)

    # -- state machine ----------------------------------------------------------------------
    def _set_state(self, new: ds402.State) -> None:
        if new is not ds402.State.OPERATION_ENABLED and self.state is ds402.State.OPERATION_ENABLED:
            self.hold_q = list(self.q)  # quick stop / brake: hold where the drive stopped
        if new is ds402.State.OPERATION_ENABLED:
            self.hold_q = [None] * len(self.axes)
            self.position_cmd = None
        self.state = new

    def controlword(self, cw: int) -> None:
        """Apply a received controlword (SDO or PDO)."""
        if not self.node.is_drive:
            return
        self._set_state(ds402.drive_transition(self.state, cw, self.cw_prev, fault=self.fault))
        self.cw_prev = cw

    def torque(self, slot: int, q: float, qd: float) -> float:
        """The joint torque [N m] or force [N] axis ``slot`` produces this cycle."""
        self.q[slot], self.qd[slot] = q, qd
        axis = self.axes[slot]
        u, lim = axis.units, axis.limits
        if u is None or lim is None:
            return 0.0
        peak = lim.torque
        kp, kd = HOLD_STIFFNESS * peak, HOLD_DAMPING * peak
        S = ds402.State
        if self.state is S.OPERATION_ENABLED and self.mode == ds402.MODE_CST:
            tau = u.permille_to_torque(self.torque_cmd[slot])
        elif self.state is S.OPERATION_ENABLED and self.mode == ds402.MODE_CSP:
            target = q if self.position_cmd is None else u.ticks_to_position(self.position_cmd)
            tau = kp * (target - q) - kd * qd + u.permille_to_torque(self.offset_cmd)
        elif self.state is S.QUICK_STOP_ACTIVE or axis.brake:
            hold = self.hold_q[slot]
            if hold is None:
                hold = self.hold_q[slot] = q
            tau = kp * (hold - q) - kd * qd  # quick-stop ramp / brake engaged
        else:
            tau = 0.0
        self.tau[slot] = max(-peak, min(peak, tau))
        return self.tau[slot]

    # -- PDOs -------------------------------------------------------------------------------
    def _load_mapping(self) -> None:
        """Read the PDO mapping the master wrote into this node's dictionary."""
        get = self.local.get_data
        net = self.twin.network
        for cob, _ in self.rpdo:
            net.unsubscribe(cob, self._on_rpdo)
        self.rpdo, self.tpdo = [], []
        for k in range(N_PDO):
            for com, mapping, rx in ((0x1400, 0x1600, True), (0x1800, 0x1A00, False)):
                cob = int.from_bytes(get(com + k, 1), "little")
                n = get(mapping + k, 0)[0]
                if cob & 0x8000_0000 or n == 0:
                    continue
                entries = [int.from_bytes(get(mapping + k, s), "little") for s in range(1, n + 1)]
                layout = PdoLayout.from_entries(entries)
                (self.rpdo if rx else self.tpdo).append((cob & 0x7FF, layout))
                if rx:
                    net.subscribe(cob & 0x7FF, self._on_rpdo)
        self._dirty = False

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.twin.count_rx(len(data))
        if not self.alive or self.local.nmt._state != NMT_OPERATIONAL or self.twin.lose_rpdo():
            return
        for cob, layout in self.rpdo:
            if cob == can_id and len(data) == layout.size:
                for (index, sub), value in zip(layout.objects, layout.unpack(data), strict=True):
                    if index == 0x6040:
                        self.controlword(value)
                    elif index == 0x6071:
                        self.torque_cmd[0] = value
                    elif index == 0x607A:
                        self.position_cmd = value
                    elif index == 0x60B2:
                        self.offset_cmd = value
                    elif index == 0x2100 and 1 <= sub <= len(self.axes):
                        self.torque_cmd[sub - 1] = value

    def on_sync(self, state: JointState) -> None:
        """After physics: send transmit PDOs and, when due, the heartbeat."""
        if not self.alive:
            return
        t = state.t
        if self.heartbeat_ms and t - self._last_hb >= self.heartbeat_ms / 1000.0 - 1e-9:
            self._last_hb = t
            self._send_heartbeat()
        if self.local.nmt._state != NMT_OPERATIONAL or not self.node.is_drive:
            return
        if self._dirty:
            self._load_mapping()
        for slot, axis in enumerate(self.axes):
            j = axis.joint_index
            assert j is not None
            self.q[slot], self.qd[slot] = float(state.q[j]), float(state.qd[j])
        for cob, layout in self.tpdo:
            values = [self._value(key) or 0 for key in layout.objects]
            self.twin.send(cob, layout.pack(*values), pdo=True)
