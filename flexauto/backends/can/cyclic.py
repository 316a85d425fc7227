"""The cyclic exchange of a :class:`~flexauto.backends.can.plant.CanPlant` and its supervision.

Each cycle: receive PDOs (torques in mode 10, position targets in modes 7 and 8), SYNC, the
master's own heartbeat when due (the drives' consumers watch it), the drives' transmit PDOs,
supervision. After a fault the master commands quick stop and keeps cycling (the caller keeps
logging) until every axis is at rest or ``STOP_TIMEOUT`` passed; only then
:class:`~flexauto.backends.can.faults.CanFault` is raised, carrying the stop's record: time
to rest, largest speed after the fault, drift per axis.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import can
import numpy as np

from flexauto.backends.base import JointState
from flexauto.backends.can import ds402
from flexauto.backends.can.clamp import clamp_position_target, clamp_torque
from flexauto.backends.can.faults import CanFault, FaultKind
from flexauto.backends.can.inject import Injection
from flexauto.backends.can.layout import AxisLimits, node_pdos
from flexauto.backends.can.supervise import first_fault

if TYPE_CHECKING:
    from flexauto.backends.can.plant import CanPlant

__all__ = ["Cyclic"]

SAFE_STOP_CYCLES = 3
INJECTED_OVERRUN = 10.0  # periods an injected overrun makes a cycle late
STOP_TIMEOUT = 1.0  # [s] after a fault: raise even if not every axis is at rest
REST_SPEED = 0.01  # [rad/s] (or m/s): an axis slower than this is at rest
REST_CYCLES = 5  # consecutive cycles every axis must be at rest


class Cyclic:
    """PDO and SYNC exchange, state estimate and fault supervision (one per plant)."""

    def __init__(
        self,
        plant: CanPlant,
        limits: list[AxisLimits],
        q0: np.ndarray,
        inject: tuple[Injection, ...],
    ) -> None:
        self.p, cfg = plant, plant.config
        self.period = cfg.period
        self.drives = plant.drives
        self.idx = np.array([d.joint_index for d in self.drives], dtype=int)
        self.units = [d.units for d in self.drives]
        lim = limits  # drive (axis) order
        self.lower = np.array([x.lower for x in lim])
        self.upper = np.array([x.upper for x in lim])
        self.vmax = np.array([x.velocity for x in lim]) * plant.speed_scale
        self.tmax = np.array([x.torque for x in lim])
        self.hold = np.array([not d.brake for d in self.drives])
        self.k, self.t = 0, 0.0
        self.q, self.qd = q0.copy(), np.zeros_like(q0)
        self.tau = np.zeros(len(self.drives))
        self.position_target: np.ndarray | None = None
        self._pos_prev = self.q[self.idx].copy()
        self.rx_k = {d.node_id: 0 for d in self.drives}
        self.sw = {d.node_id: 0 for d in self.drives}
        self.missed = {d.node_id: 0 for d in self.drives}
        self.missed_total = 0
        self.hb = {n.node_id: 0.0 for n in plant.nodes}
        self.emcy: list[tuple[int, int, int]] = []  # (node id, error code, cycle received)
        self.overruns = sorted(i.t for i in inject if i.kind == "overrun")
        self.silent_at = min((i.t for i in inject if i.kind == "master-silent"), default=None)
        self.silent = False
        self.mode = plant.mode
        self.profiled = any(d.profile is not None for d in self.drives)
        self._hb_last = -1.0
        self.error_times: list[float] = []
        self.pending: CanFault | None = None  # detected, stop in progress
        self._fault_q: np.ndarray | None = None
        self._fault_t = 0.0
        self._rest_count = 0
        self._max_speed: np.ndarray | None = None
        self.stop: dict[str, object] | None = None
        self.frames_tx = {d.node_id: 0 for d in self.drives}
        self._cycles_short = 0
        self.frames_rx = {d.node_id: 0 for d in self.drives}
        self._slots: dict[int, list[int]] = {}  # node id -> its axes (drive order)
        for i, d in enumerate(self.drives):
            self._slots.setdefault(d.node_id, []).append(i)
        self.node_ids = list(self._slots)
        self._pdos = {
            nid: node_pdos(self.drives[s[0]], cfg, plant.mode) for nid, s in self._slots.items()
        }
        self._got = 0
        self._expect = 0
        self._t0 = time.monotonic()
        self._deadline = self._t0 + self.period
        self.sync_times: list[float] = []
        self.deadline_misses = 0
        self._missed_deadline = False
        self.stopped = False
        self.fault: CanFault | None = None
        net = plant.network
        for nid in self.node_ids:
            net.subscribe(0x180 + nid, self._on_tpdo)
        for n in plant.nodes:
            net.subscribe(0x700 + n.node_id, self._on_heartbeat)
            net.subscribe(0x80 + n.node_id, self._on_emcy)

    # -- reception (from _pump(): the cyclic loop is single-threaded on the master) ----------
    def now(self) -> float:
        """Supervision clock [s]: plant time in lock-step, monotonic time in real time."""
        return time.monotonic() - self._t0 if self.p.realtime else self.t

    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        nid = can_id - 0x180
        tpdo = self._pdos[nid][1]
        if len(data) != tpdo.size:
            return  # malformed: counts as missed
        sw, *positions = tpdo.unpack(data)
        dk = self.k - self.rx_k[nid]
        for i, pos in zip(self._slots[nid], positions, strict=False):  # torque actual unused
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

    # -- commands ---------------------------------------------------------------------------
    def command(self, tau: np.ndarray) -> None:
        """Clamp and keep the torques for the next cycle (drive order); ignored while
        stopping."""
        if self.pending is not None or self.fault is not None:
            return
        self.tau = clamp_torque(
            tau[self.idx],
            self.q[self.idx],
            self.qd[self.idx],
            self.lower,
            self.upper,
            self.vmax,
            self.tmax,
        )

    def _frames(self, stop: bool) -> list[tuple[int, bytes]]:
        if self.profiled:
            return self._profile_frames(stop)
        pos = None
        if self.mode != ds402.MODE_CST:
            want = self.position_target[self.idx] if self.position_target is not None else None
            pos = clamp_position_target(
                self.q[self.idx] if want is None else want,
                self._pos_prev,
                self.lower,
                self.upper,
                self.vmax,
                self.period,
            )
            self._pos_prev = pos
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

    def _profile_frames(self, stop: bool) -> list[tuple[int, bytes]]:
        """Receive PDOs of profile drives: controlword + torque (10) or position (7, 8)."""
        out = []
        pos = None
        if self.mode != ds402.MODE_CST:
            want = self.position_target[self.idx] if self.position_target is not None else None
            pos = clamp_position_target(
                self._pos_prev if want is None else want,
                self._pos_prev,
                self.lower,
                self.upper,
                self.vmax,
                self.period,
            )
            self._pos_prev = pos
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
        frames = self._frames(stop)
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

    def cycle(self) -> None:
        """One control cycle and its supervision; after a fault, one cycle of the stop, and
        CanFault once every axis is at rest (or the stop timed out)."""
        if self.fault is not None:
            raise self.fault  # stopped: every later cycle reports the fault that stopped it
        late = 0.0
        if self.p.realtime and self.k == 0:  # the clock starts with the first cycle
            self._t0 = self._deadline = time.monotonic()
            self.hb = dict.fromkeys(self.hb, 0.0)
        if self.p.realtime and not self.silent:  # paced, the stop's cycles too
            self._expect = 0
            self._pump(until=self._deadline)  # heartbeats, EMCY, late PDOs while waiting
            late = max(0.0, time.monotonic() - self._deadline)
            self._deadline += self.period
            self._missed_deadline = late > self.period / 2
        if self.pending is not None:
            self._exchange(stop=True)
            self._watch_stop()
            return
        if self.silent_at is not None and self.t + 1e-9 >= self.silent_at and not self.silent:
            self.silent = True
            self._fault("master-silent", 0, "the master stopped sending (SYNC, PDOs, heartbeat)")
            return
        if self.overruns and self.t + 1e-9 >= self.overruns[0]:
            self.overruns.pop(0)
            late = INJECTED_OVERRUN * self.period
        limit = self.p.config.overrun_periods
        if late > limit * self.period:
            self._fault(
                "sync-overrun",
                0,
                f"cycle {self.k + 1} started {1000 * late:.1f} ms after its deadline (limit "
                f"{limit:g} periods of {1000 * self.period:g} ms)",
            )
            return
        self._exchange()
        if self.pending is None:
            self._supervise()

    def _supervise(self) -> None:
        found = first_fault(self)
        if found is not None:
            self._fault(*found)

    def _speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and speeds of the drive axes for the stop record: the twin's exact
        state in lock-step, else the bus estimate."""
        s = self.p.true_state()
        return np.asarray(s.q)[self.idx], np.asarray(s.qd)[self.idx]

    # -- stopping ---------------------------------------------------------------------------
    def _stop_action(self) -> str:
        """Freeze the held torques; say what the stop does."""
        self.tau = np.where(self.hold, self.tau, 0.0)
        quick = [d.node_id for d, h in zip(self.drives, self.hold, strict=True) if not h]
        held = [d.node_id for d, h in zip(self.drives, self.hold, strict=True) if h]
        return f"quick stop on nodes {quick}" + (f", holding torque on {held}" if held else "")

    def _safe_stop(self) -> str:
        hold = self.tau.copy()
        for _ in range(SAFE_STOP_CYCLES):
            self.tau = np.where(self.hold, hold, 0.0)
            self._exchange(stop=True)
            if self.p.realtime:
                time.sleep(self.period)  # one command per SYNC period
        self.stopped = True
        quick = [d.node_id for d, h in zip(self.drives, self.hold, strict=True) if not h]
        held = [d.node_id for d, h in zip(self.drives, self.hold, strict=True) if h]
        return f"quick stop on nodes {quick}" + (f", holding torque on {held}" if held else "")

    def _fault(self, kind: FaultKind, node: int, detail: str) -> None:
        """Start the stop: quick stop from now on, CanFault once all axes are at rest."""
        t = self.t
        if self.silent:
            action = "drives left to their master-loss reaction (0x1016 / 0x6007)"
        else:
            action = self._stop_action()
        self.pending = CanFault(kind, node, t, f"{detail}; {action}")
        self._fault_t = t
        self._fault_q, qd = self._speeds()
        self._max_speed = np.abs(qd)
        self._rest_count = 0
        self._watch_stop()

    def _watch_stop(self) -> None:
        assert self.pending is not None and self._fault_q is not None
        assert self._max_speed is not None
        q, qd = self._speeds()
        self._max_speed = np.maximum(self._max_speed, np.abs(qd))
        self._rest_count = self._rest_count + 1 if np.all(np.abs(qd) < REST_SPEED) else 0
        elapsed = self.t - self._fault_t
        at_rest = self._rest_count >= REST_CYCLES
        if not at_rest and elapsed < STOP_TIMEOUT:
            return
        rest_t = max(0.0, elapsed - (REST_CYCLES - 1) * self.period) if at_rest else None
        self.stop = {
            "fault_t_s": self._fault_t,
            "at_rest": at_rest,
            "time_to_rest_s": rest_t,
            "max_speed_after_fault": self._max_speed.round(6).tolist(),
            "drift": (q - self._fault_q).round(6).tolist(),
            "axes": [d.node_id for d in self.drives],
        }
        self.stopped = True
        fault = self.pending
        self.pending = None
        rest = f"at rest after {rest_t:.3f} s" if at_rest else "NOT at rest after the timeout"
        self.fault = CanFault(fault.kind, fault.node, fault.t, f"{fault.detail}; {rest}")
        self.fault.stop = self.stop
        raise self.fault

    def shutdown(self) -> None:
        """Quick stop on every drive (close)."""
        if not self.stopped and not self.silent:
            self.hold[:] = False
            self._safe_stop()

    def read(self) -> JointState:
        """The current estimate (model order)."""
        return JointState(self.t, self.q.copy(), self.qd.copy())

    def stats(self) -> dict[str, object]:
        """Cycle statistics: cycles, missed PDOs and cycles, deadline misses, SYNC period and
        jitter [s], error frames, frames sent / received / lost per node."""
        periods = np.diff(self.sync_times) if len(self.sync_times) > 1 else np.zeros(1)
        nominal = self.period if self.p.realtime else float(np.mean(periods))
        jitter = np.abs(periods - nominal)
        return {
            "cycles": self.k,
            "missed_pdos": self.missed_total,
            "missed_cycles": self._missed_cycles(),
            "deadline_misses": self.deadline_misses,
            "p99_period_s": float(np.percentile(periods, 99)),
            "mean_period_s": float(np.mean(periods)),
            "sync_jitter_s": {
                "clock": "wall" if self.p.realtime else "host (lock-step, no deadline)",
                "p50": float(np.percentile(jitter, 50)),
                "p99": float(np.percentile(jitter, 99)),
                "max": float(np.max(jitter)),
            },
            "error_frames": len(self.error_times),
            "frames": {
                str(nid): {
                    "sent": self.frames_tx.get(nid, 0),
                    "received": self.frames_rx.get(nid, 0),
                    "lost": max(0, self.k - self.frames_rx.get(nid, 0)),
                }
                for nid in self.node_ids
            },
        }

    def _missed_cycles(self) -> int:
        """Cycles in which at least one drive's transmit PDO did not arrive."""
        return self._cycles_short
