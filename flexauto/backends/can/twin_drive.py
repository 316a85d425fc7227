"""One simulated node of the CAN twin: a CiA 402 drive axis, a tool node or an identity-only
node.

The node keeps its state machine, mode and targets as plain values, per axis where it
serves several (the gripper's tool node); SDO reads of the live objects (statusword, actual
values) are answered by a read callback, SDO writes of the controlword and mode by a write
callback, so SDO and PDO access see the same drive. Like real drives it refuses to remap a
PDO that is enabled or whose mapping count was not cleared first (abort 0x06040043), to map
an object its dictionary marks unmappable (0x06040041) or does not have (0x06020000), and a
mode 0x6502 does not list (0x06090030).

Modes: cyclic synchronous torque (10) applies the target torque; cyclic synchronous position
(8) and interpolated position (7, setpoints in 0x60C1:1, followed while controlword bit 4
is set) run the drive's own position loop (PID on position with the setpoints' velocity as
feed-forward). A heartbeat consumer (0x1016) watches the master: when its heartbeat stops,
the drive sends EMCY 0x8130 and reacts per 0x6007 (1 fault, 2 disable voltage, 3 quick stop)
or, without 0x6007, as its profile says. A fault reset clears FAULT once the cause is gone.

The parts: the state and state machine (:mod:`~flexauto.backends.can.twin_drive_state`),
the motion (:mod:`~flexauto.backends.can.twin_drive_motion`), heartbeats and the lost
master (:mod:`~flexauto.backends.can.twin_drive_heartbeat`), the dictionary access
(:mod:`~flexauto.backends.can.twin_drive_sdo`); this module adds the node's life cycle and
its PDOs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import canopen
from canopen.sdo import SdoAbortedError

from flexauto.backends.base import JointState
from flexauto.backends.can import ds402
from flexauto.backends.can.layout import BusNode
from flexauto.backends.can.pdo import PdoLayout
from flexauto.backends.can.twin_drive_sdo import DriveObjects

if TYPE_CHECKING:
    from flexauto.backends.can.twin import CanTwin

__all__ = ["TwinDrive"]

NMT_OPERATIONAL = 5
NMT_PRE_OPERATIONAL = 127


class TwinDrive(DriveObjects):
    """A simulated node serving ``axes`` (one BusNode per axis; an identity-only node: one
    BusNode without a joint)."""

    def __init__(self, axes: Sequence[BusNode], local: canopen.LocalNode, twin: CanTwin) -> None:
        super().__init__(axes, local, twin)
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
        """Stop answering and hearing anything (a node cut off the bus): it sends nothing,
        and its heartbeat consumer loses the master, so it reacts as set up for that."""
        self.alive = False
        self.deaf = True
        net = self.twin.network
        net.unsubscribe(self.local.sdo.rx_cobid, self.local.sdo.on_request)
        for cob, _ in self.rpdo:
            net.unsubscribe(cob, self._on_rpdo)
        self.rpdo = []

    def _on_nmt(self) -> None:
        if self.alive and self.node.is_drive and self.local.nmt._state == NMT_OPERATIONAL:
            self._load_mapping()
        self._send_heartbeat()

    # -- PDOs -------------------------------------------------------------------------------
    def _load_mapping(self) -> None:
        """Read the PDO mapping the master wrote into this node's dictionary."""
        get = self.local.get_data
        net = self.twin.network
        for cob, _ in self.rpdo:
            net.unsubscribe(cob, self._on_rpdo)
        self.rpdo, self.tpdo = [], []
        for com, mapping, rx, count in (
            (0x1400, 0x1600, True, self.n_rpdo),
            (0x1800, 0x1A00, False, self.n_tpdo),
        ):
            for k in range(count):
                try:
                    cob = int.from_bytes(get(com + k, 1), "little")
                    n = get(mapping + k, 0)[0]
                    trans = get(com + k, 2)[0]
                    entries = [
                        int.from_bytes(get(mapping + k, s), "little") for s in range(1, n + 1)
                    ]
                except SdoAbortedError:
                    continue  # a PDO the device describes without values
                if cob & 0x8000_0000 or n == 0:
                    continue
                layout = PdoLayout.from_entries(entries)
                if rx:
                    self.rpdo.append((cob & 0x7FF, layout))
                    net.subscribe(cob & 0x7FF, self._on_rpdo)
                else:
                    self.tpdo.append((cob & 0x7FF, layout, trans))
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
                        self._set_setpoint(value)
                    elif index == 0x60C1 and sub == 1:
                        self._set_setpoint(value)
                    elif index == 0x6060:
                        with contextlib.suppress(SdoAbortedError):  # a PDO cannot be
                            self.set_mode(value)  # refused: the mode stays
                    elif index == 0x60B2:
                        self.offset_cmd = value
                    elif index == 0x2100 and 1 <= sub <= len(self.axes):
                        self.torque_cmd[sub - 1] = value

    def on_tick(self, state: JointState, t: float) -> None:
        """After physics: positions, the heartbeat when due, the heartbeat consumer.

        Args:
            state: The plant's state after the step.
            t: The twin's clock [s] (plant time in lock-step, wall time when serving).
        """
        for slot, axis in enumerate(self.axes):
            j = axis.joint_index
            if j is not None:
                self.q[slot], self.qd[slot] = float(state.q[j]), float(state.qd[j])
        self._check_consumer(t)
        if not self.alive:
            return
        if self.heartbeat_ms and t - self._last_hb >= self.heartbeat_ms / 1000.0 - 1e-9:
            self._last_hb = t
            self._send_heartbeat()

    def send_tpdos(self, sync: bool | None) -> None:
        """Transmit PDOs: synchronous ones (types 1..240, every n-th SYNC) on ``sync``,
        asynchronous ones (254, 255) otherwise; ``None``: both (lock-step SYNC)."""
        if not self.alive or self.local.nmt._state != NMT_OPERATIONAL or not self.node.is_drive:
            return
        if self._dirty:
            self._load_mapping()
        if sync is not False:
            self._sync_count += 1
        for cob, layout, trans in self.tpdo:
            synchronous = 1 <= trans <= 240
            if sync is not None and synchronous != sync:
                continue
            if synchronous and self._sync_count % trans:
                continue
            values = [self._value(key) or 0 for key in layout.objects]
            self.twin.send(cob, layout.pack(*values), pdo=True)

    def on_sync(self, state: JointState) -> None:
        """Lock-step: after physics, the tick and every transmit PDO."""
        self.on_tick(state, state.t)
        self.send_tpdos(None)
