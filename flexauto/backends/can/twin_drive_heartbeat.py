"""Heartbeats of a simulated node of the twin, and its reaction to a lost master.

The node produces its heartbeat (0x1017) on the twin's clock. A heartbeat consumer (0x1016)
watches the master: when its heartbeat stops, the drive sends EMCY 0x8130 and reacts per
0x6007 (1 fault, 2 disable voltage, 3 quick stop) or, without 0x6007, as its profile says.
Once the master is heard again, a fault reset clears FAULT.
"""

from __future__ import annotations

from canopen.sdo import SdoAbortedError

from flexauto.backends.can import ds402
from flexauto.backends.can.profile import has_object
from flexauto.backends.can.twin_drive_state import DriveState

__all__ = ["COMM_LOSS_ACTIONS", "EMCY_COMM_LOSS", "DriveHeartbeat"]

EMCY_COMM_LOSS = 0x8130  # heartbeat (life guard) error
COMM_LOSS_ACTIONS = {0: "none", 1: "fault", 2: "disable-voltage", 3: "quick-stop"}


class DriveHeartbeat(DriveState):
    """Heartbeat producer and consumer (a part of
    :class:`~flexauto.backends.can.twin_drive.TwinDrive`)."""

    def _send_heartbeat(self) -> None:
        if self.alive and self.heartbeat_on:
            state = bytes([self.local.nmt._state])
            self.twin.network.send_message(0x700 + self.node.node_id, state)

    def _set_consumer(self, sub: int, value: int) -> None:
        """A heartbeat consumer entry: producer node id (bits 16..23) and time (ms)."""
        producer, ms = value >> 16 & 0xFF, value & 0xFFFF
        entries = {}
        for s in range(1, 128):
            try:
                raw = int.from_bytes(self.local.get_data(0x1016, s), "little")
            except SdoAbortedError:
                break
            if s == sub:
                raw = value
            if raw >> 16 & 0xFF and raw & 0xFFFF:
                entries[raw >> 16 & 0xFF] = (raw & 0xFFFF) / 1000.0
        self.consumer = entries
        net = self.twin.network
        if producer and ms:
            net.subscribe(0x700 + producer, self._on_heartbeat)

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if self.deaf:
            return
        self.seen[can_id - 0x700] = self.twin.now()
        if self.comm_lost and self.comm_loss_t is not None:
            self.comm_lost = False
            self.clear_cause()  # the master is back: a fault reset may clear the fault

    def comm_loss_action(self) -> str:
        """What the drive does when it loses the master (0x6007, else its profile)."""
        if has_object(self.local.object_dictionary, 0x6007):
            code = int.from_bytes(self.local.get_data(0x6007, 0), "little", signed=True)
            return COMM_LOSS_ACTIONS.get(code, "fault")
        return self.comm_loss_default

    def _check_consumer(self, t: float) -> None:
        if self.comm_lost or not self.node.is_drive:
            return
        for producer, timeout in self.consumer.items():
            seen = self.seen.get(producer)
            if seen is None:
                continue  # monitoring starts with the first heartbeat received
            if t - seen > timeout + 1e-9:
                self._lose_master(t)
                return

    def _lose_master(self, t: float) -> None:
        self.comm_lost, self.comm_loss_t = True, t
        self.twin.comm_losses.append((self.node.node_id, t))
        action = self.comm_loss_action()
        S = ds402.State
        if action == "fault":
            self.set_fault(EMCY_COMM_LOSS, persistent=True)
            return
        if self.alive:
            self.local.emcy.send(EMCY_COMM_LOSS, 0x10)
        if action == "quick-stop" and self.state is S.OPERATION_ENABLED:
            self._set_state(S.QUICK_STOP_ACTIVE)
        elif action == "disable-voltage":
            self._set_state(S.SWITCH_ON_DISABLED)
