"""The cyclic master's bus exchange: receive PDOs out, SYNC, heartbeat, transmit PDOs in.

Each exchange packs the drives' receive PDOs (torques in mode 10, clamped position targets
in modes 7 and 8, quick stop while stopping), sends them with SYNC and the master's own
heartbeat when due (the drives' consumers watch it), then handles what came back: transmit
PDOs (statusword, positions, hence the velocity estimate), heartbeats, EMCY and error
frames. In lock-step the twin is pumped after SYNC; in real time the master waits until the
cycle's transmit PDOs are in or the next SYNC is due. The cyclic loop is single-threaded.
"""

from __future__ import annotations

import time

import can
import numpy as np

from flexauto.backends.can import ds402
from flexauto.backends.can.clamp import clamp_position_target
from flexauto.backends.can.cyclic_stop import FaultStop

__all__ = ["CyclicIO"]


class CyclicIO(FaultStop):
    """PDO and SYNC exchange with the drives (a part of
    :class:`~flexauto.backends.can.cyclic.Cyclic`)."""

    # -- reception (from _pump(): the cyclic loop is single-threaded on the master) ----------
    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - 0x180
        tpdo = self._pdos[nid][1]
        if len(data) != tpdo.size:
            return  # malformed: counts as missed
        sw, *positions = values = tpdo.unpack(data)
        dk = self.k - self.rx_k[nid]
        at = self._torque_at[nid]
        if at is not None:  # torque actual (single-axis drives map it after the position)
            i = self._slots[nid][0]
            u = self.units[i]
            assert u is not None
            self.tau_actual[self.idx[i]] = u.permille_to_torque(values[at])
        for i, pos in zip(self._slots[nid], positions, strict=False):  # torque actual skipped
            j = self.idx[i]
            u = self.units[i]
            assert u is not None
            q = u.ticks_to_position(pos)
            if self.rx_k[nid] and dk > 0:
                self.qd[j] = (q - self.q[j]) / (dk * self.period)
            self.q[j] = q
        self.sw[nid] = sw
        self.rx_k[nid] = self.k
        self.frames_rx[nid] += 1
        self._got += 1

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.hb[can_id - 0x700] = self.now()

    def _on_emcy(self, can_id: int, data: bytearray, timestamp: float) -> None:
        code = int.from_bytes(bytes(data[:2]), "little")
        if code:
            self.emcy.append((can_id - 0x80, code, self.k))

    def _pump(self, until: float | None = None) -> None:
        """Handle received frames: those waiting (``until`` None), or, in real time, every
        frame until the monotonic time ``until`` or until this cycle's PDOs are all in."""
        bus = self.p.network.bus
        assert bus is not None
        while True:
            wait = 0.0
            if until is not None:
                if self._got >= self._expect > 0:
                    return
                wait = until - time.monotonic()
                if wait <= 0.0:
                    return
            msg = bus.recv(wait)
            if msg is None:
                if until is None:
                    return
                continue
            if msg.is_error_frame:
                self.p.bus_errors.count += 1
                self.error_times.append(self.now())
            elif not msg.is_remote_frame:
                self.p.network.notify(msg.arbitration_id, msg.data, msg.timestamp)

    # -- what the master sends --------------------------------------------------------------
    def _frames(self, stop: bool) -> list[tuple[int, bytes]]:
        if self.profiled:
            return self._profile_frames(stop)
        pos = self._position_setpoint(self.q[self.idx])
        out = []
        for nid, slots in self._slots.items():
            rp = self._pdos[nid][0]
            quick = stop and not self.hold[slots[0]]
            cw = ds402.CW_QUICK_STOP if quick else ds402.CW_ENABLE_OPERATION
            trq = []
            for i in slots:
                u = self.units[i]
                assert u is not None
                trq.append(0 if quick else u.torque_to_permille(float(self.tau[i])))
            if self.drives[slots[0]].is_tool or pos is None:
                out.append((0x200 + nid, rp.pack(cw, *trq)))
            else:
                u = self.units[slots[0]]
                assert u is not None
                ticks = u.position_to_ticks(pos[slots[0]])
                out.append((0x200 + nid, rp.pack(cw, ticks, trq[0])))
        return out

    def _position_setpoint(self, hold: np.ndarray) -> np.ndarray | None:
        """This cycle's position setpoints of the drives (None in torque mode): the target,
        or ``hold`` without one, clamped to the limits and to what the speed limit allows
        from the last setpoint."""
        if self.mode == ds402.MODE_CST:
            return None
        want = self.position_target[self.idx] if self.position_target is not None else None
        pos = clamp_position_target(
            hold if want is None else want,
            self._pos_prev,
            self.lower,
            self.upper,
            self.vmax,
            self.period,
        )
        self._pos_prev = pos
        return pos

    def _profile_frames(self, stop: bool) -> list[tuple[int, bytes]]:
        """Receive PDOs of profile drives: controlword + torque (10) or position (7, 8)."""
        out = []
        pos = self._position_setpoint(self._pos_prev)
        cw_run = ds402.CW_ENABLE_OPERATION | (0x10 if self.mode == ds402.MODE_IP else 0)
        for nid, slots in self._slots.items():
            i = slots[0]
            rp = self._pdos[nid][0]
            cw = ds402.CW_QUICK_STOP if stop else cw_run
            u = self.units[i]
            assert u is not None
            if pos is None:
                value = 0 if stop else u.torque_to_permille(float(self.tau[i]))
            else:
                value = u.position_to_ticks(float(pos[i]))
            out.append((0x200 + nid, rp.pack(cw, value)))
        return out

    def _heartbeat(self) -> None:
        """The master's own heartbeat (NMT state operational) when due."""
        hb = self.p.config.heartbeat_ms / 1000.0
        now = self.now()
        if hb and now - self._hb_last >= hb - 1e-9:
            self._hb_last = now
            self.p.network.send_message(0x700 + self.p.config.master_id, b"\x05")

    # -- one exchange -----------------------------------------------------------------------
    def _exchange(self, stop: bool = False) -> None:
        self.k += 1
        if self.silent:
            self.t = self.k * self.period
            twin = self.p.twin
            if twin is not None and not self.p.realtime:
                twin.idle()  # time passes for the drives; the master sends nothing
            elif self.p.realtime:
                time.sleep(self.period)
            return
        self._send(self._frames(stop), stop)
        self.sync_times.append(time.monotonic())
        if self.p.realtime:
            # the cycle's transmit PDOs must be in before the next SYNC is due
            self._pump(until=self._deadline)
            if self._got < self._expect:
                self._missed_deadline = True
            self.deadline_misses += self._missed_deadline
            self._missed_deadline = False
        else:
            assert self.p.twin is not None
            self.p.twin.pump()
            self._pump()
        self._cycles_short += self._got < self._expect
        self.t = self.k * self.period

    def _send(self, frames: list[tuple[int, bytes]], stop: bool) -> None:
        """Receive PDOs, SYNC and the heartbeat when due; a send failure is a bus-error
        fault (not while stopping)."""
        self._expect = len(self.node_ids)
        self._got = 0
        net = self.p.network
        try:
            for cob, data in frames:
                net.send_message(cob, data)
                self.frames_tx[cob - 0x200] = self.frames_tx.get(cob - 0x200, 0) + 1
            net.send_message(0x80, b"")
            self._heartbeat()
        except can.CanError as exc:
            if not stop:
                self._fault("bus-error", 0, f"sending failed: {exc}")
