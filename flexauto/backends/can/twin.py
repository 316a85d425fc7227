"""The CAN digital twin: simulated CiA 402 drives on python-can's virtual bus.

One ``canopen.LocalNode`` per bus node (:func:`~flexauto.backends.can.layout.bus_layout`),
each with the identity of its real module, answering SDO and NMT like a drive. A LocalNode
sends no PDOs by itself, so the twin subscribes to SYNC and to its drives' receive PDOs:
received PDOs set the drives' targets; on SYNC every drive applies its target through its
state machine, the MuJoCo plant advances one period (torques -> physics -> positions) and
each drive transmits its transmit PDOs, packed from the mapping the master wrote over SDO.

Lock-step (default): the master calls :meth:`CanTwin.pump` after each SYNC, so the run is
deterministic and as fast as the host allows. Real time: :meth:`CanTwin.start_thread` runs
the twin on its own receive thread and the master paces SYNC from a monotonic clock.
The twin keeps the bus timing: transmit PDOs that would not fit into the cycle at the
configured bitrate wait for the next cycle's bus time (a full transmit queue loses the
oldest). Heartbeats run on the twin's clock.

Serving (:meth:`CanTwin.serve`, ``flexauto twin``): on any python-can interface, the twin
runs on its own wall clock (physics, heartbeats and the drives' heartbeat consumers every
period, whether or not a master sends SYNC); SYNC only triggers the synchronous transmit
PDOs, so any master (a PLC, ros2_canopen, a canopen script) can drive it.

Nodes with a drive profile are built from their EDS/DCF (canopen's importer): the file's
dictionary, PDO counts and default mappings, with the identity (0x1018), rated torque
(0x6076), limits and supported modes set as the commissioned device would report them
(:mod:`flexauto.backends.can.twin_od`).
"""

from __future__ import annotations

import threading
import time

import can
import canopen
import numpy as np

from flexauto.backends.base import JointState, Plant
from flexauto.backends.can import ds402
from flexauto.backends.can.bus import FastNetwork
from flexauto.backends.can.busload import frame_bits
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.inject import Injection
from flexauto.backends.can.layout import BusNode
from flexauto.backends.can.twin_drive import TwinDrive
from flexauto.backends.can.twin_od import commission as _commission
from flexauto.backends.can.twin_od import max_velocity_ticks as _max_velocity_ticks
from flexauto.backends.can.twin_od import node_od as _node_od
from flexauto.errors import BackendError

__all__ = ["EMCY_DRIVE_FAULT", "CanTwin"]

EMCY_DRIVE_FAULT = 0x2310  # continuous over-current (device output side)
EMCY_TEMPERATURE = 0x4310  # drive temperature
TX_QUEUE = 8  # frames the drives' transmit buffers hold before the oldest is lost


class CanTwin:
    """Simulated drives of an assembly, backed by a plant.

    Args:
        nodes: The bus layout (what each node is and drives).
        plant: The physics (normally a ``MujocoPlant`` of the same assembly).
        config: Bus configuration (``interface`` must be ``virtual``).
        inject: Faults to inject.
        seed: Seed of the frame-loss draws.
        bus: Serve on this bus instead of a virtual one of ``config.channel``.
    """

    def __init__(
        self,
        nodes: tuple[BusNode, ...],
        plant: Plant,
        config: CanConfig,
        inject: tuple[Injection, ...] = (),
        seed: int = 0,
        bus: can.BusABC | None = None,
    ) -> None:
        if bus is None and config.interface != "virtual":
            raise BackendError(
                f"CAN config {config.source}: interface = {config.interface!r}: the lock-step "
                'CAN twin runs on python-can\'s virtual interface (interface = "virtual"); '
                "flexauto twin serves on any interface"
            )
        self.nodes, self.plant, self.config = nodes, plant, config
        self.drop = max((i.probability for i in inject if i.kind == "drop"), default=0.0)
        self.boot_fault = any(i.kind == "boot-fault" for i in inject)
        timed = ("fault", "emcy", "node-timeout", "heartbeat", "bus-error", "error-burst")
        self._events = sorted((i for i in inject if i.kind in timed), key=lambda i: i.t)
        self._rng = np.random.default_rng(seed)
        self.bus = bus or can.Bus(
            interface="virtual", channel=config.channel, receive_own_messages=False
        )
        self.network = FastNetwork(self.bus)
        self.peer_bus: can.BusABC | None = None  # the master's end of an in-process pair
        self.lock = threading.RLock()
        self.clocked = False  # serving: the twin's own clock steps physics, not SYNC
        self._t0 = time.monotonic()
        self._serve_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.comm_losses: list[tuple[int, float]] = []  # (node id, twin time)
        self.sdo_requests: list[tuple[int, int, int]] = []  # (node, index, sub) asked for
        self.syncs = 0
        self.drives: list[TwinDrive] = []
        self._locals: dict[int, canopen.LocalNode] = {}
        by_id: dict[int, list[BusNode]] = {}
        for node in nodes:
            by_id.setdefault(node.node_id, []).append(node)
        for axes in by_id.values():
            self._add_node(axes)
        self.network.subscribe(0x80, self._on_sync)
        self._tau = np.zeros(len(plant.joint_names))
        self._backlog: list[tuple[int, bytes]] = []  # frames waiting for bus time
        self._rx_bits = 0  # bits on the bus in the current cycle
        self._rx_pending = 0  # bits of receive PDOs since the last SYNC
        self.cycles = 0
        self.frames_dropped = 0
        self.frames_late = 0
        self.sdo_during_cyclic = 0  # SDO requests after the first SYNC (should stay 0)
        self.remap_refusals = 0  # mapping writes refused (PDO enabled or count not cleared)
        self._boot(plant.read())

    def _add_node(self, axes: list[BusNode]) -> None:
        """One simulated node serving ``axes`` (its BusNodes; the first names the node)."""
        node = axes[0]
        local = canopen.LocalNode(node.node_id, _node_od(node))
        if node.profile is not None:
            _commission(local, node, _max_velocity_ticks(node))
        self.network[node.node_id] = local
        self._locals[node.node_id] = local
        self.drives.append(TwinDrive(axes, local, self))

    def _boot(self, state: JointState) -> None:
        """Every node starts at the plant's positions and boots."""
        for drive in self.drives:
            for slot, axis in enumerate(drive.axes):
                if axis.joint_index is not None:
                    drive.q[slot] = float(state.q[axis.joint_index])
            drive.boot()

    # -- time and bus ---------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Twin (plant) time [s]."""
        return self.plant.read().t

    def now(self) -> float:
        """The twin's clock [s]: plant time in lock-step, wall time since start when serving."""
        return time.monotonic() - self._t0 if self.clocked else self.plant.read().t

    def send(self, cob_id: int, data: bytes | bytearray | list[int], *, pdo: bool = False) -> None:
        """Put a frame on the bus (PDOs subject to loss and the cycle's bit budget)."""
        payload = bytes(data)
        if pdo:
            if self.drop and self._rng.random() < self.drop:
                self.frames_dropped += 1
                return
            bits = frame_bits(len(payload))
            if self._backlog or self._rx_bits + bits > self.config.bitrate * self.config.period:
                self._queue_late(cob_id, payload)
                return
            self._rx_bits += bits
        self.network.send_message(cob_id, payload)

    def _queue_late(self, cob_id: int, payload: bytes) -> None:
        """A frame that missed this cycle's bus time waits; a full transmit queue drops."""
        self.frames_late += 1
        self._backlog.append((cob_id, payload))
        if len(self._backlog) > TX_QUEUE:
            self._backlog.pop(0)
            self.frames_dropped += 1

    def _flush_backlog(self) -> None:
        budget = self.config.bitrate * self.config.period
        while self._backlog:
            cob_id, payload = self._backlog[0]
            bits = frame_bits(len(payload))
            if self._rx_bits + bits > budget:
                return
            self._rx_bits += bits
            self._backlog.pop(0)
            self.network.send_message(cob_id, payload)

    def lose_rpdo(self) -> bool:
        """Whether a received PDO is lost (frame loss applies to both directions)."""
        if self.drop and self._rng.random() < self.drop:
            self.frames_dropped += 1
            return True
        return False

    def count_rx(self, n_bytes: int) -> None:
        """Book a frame the master sent into this cycle's bit budget."""
        self._rx_pending += frame_bits(n_bytes)

    def pump(self) -> int:
        """Lock-step: handle every frame waiting on the twin's bus; returns how many."""
        n = 0
        while (msg := self.bus.recv(0.0)) is not None:
            n += 1
            if not (msg.is_error_frame or msg.is_remote_frame):
                self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        return n

    def idle(self) -> None:
        """Lock-step: one period passes without SYNC (a silent master): physics, heartbeats
        and the drives' heartbeat consumers run, no transmit PDO is triggered."""
        self.pump()
        with self.lock:
            self._step()
            state = self.plant.read()
            for drive in self.drives:
                drive.on_tick(state, state.t)

    def serve(self) -> None:
        """Serve in real time on the twin's own clock until :meth:`stop_serving`."""
        self.clocked = True
        self._t0 = time.monotonic()
        if self.network.notifier is None:
            self.network.connect()
        self._stop.clear()
        self._serve_thread = threading.Thread(target=self._serve_loop, daemon=True)
        self._serve_thread.start()

    def _serve_loop(self) -> None:
        period = self.config.period
        deadline = time.monotonic()
        while not self._stop.is_set():
            deadline += period
            with self.lock:
                self._step()
                state = self.plant.read()
                t = self.now()
                for drive in self.drives:
                    drive.on_tick(state, t)
                    drive.send_tpdos(False)
            wait = deadline - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
            else:
                deadline = time.monotonic()  # fell behind: no burst of catch-up steps

    def stop_serving(self) -> None:
        """Stop the serving thread (the bus stays open until :meth:`close`)."""
        self._stop.set()
        if self._serve_thread is not None:
            self._serve_thread.join(2.0)
            self._serve_thread = None

    def start_thread(self) -> None:
        """Answer on a receive thread of its own (setup over SDO, or real-time runs)."""
        if self.network.notifier is None:
            self.network.connect()

    def stop_thread(self) -> None:
        """Back to lock-step pumping."""
        if self.network.notifier is not None:
            self.network.notifier.stop(2.0)
            self.network.notifier = None

    # -- the cycle ------------------------------------------------------------------------
    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self.syncs += 1
            self._rx_bits, self._rx_pending = self._rx_pending + frame_bits(0), 0
            self._flush_backlog()
            if self.clocked:
                for drive in self.drives:
                    drive.send_tpdos(True)
                return
            self._step()
            state = self.plant.read()
            for drive in self.drives:
                drive.on_sync(state)

    def _step(self) -> None:
        """Injections due, every axis's torque, one physics period."""
        state = self.plant.read()
        t = time.monotonic() - self._t0 if self.clocked else state.t
        while self._events and self._events[0].t <= t + 1e-9:
            self._trigger(self._events.pop(0))
        tau = self._tau
        tau[:] = 0.0
        for drive in self.drives:
            for slot, axis in enumerate(drive.axes):
                j = axis.joint_index
                if j is not None:
                    tau[j] = drive.torque(slot, float(state.q[j]), float(state.qd[j]))
        self.plant.apply(tau)
        self.plant.advance()
        self.cycles += 1

    @property
    def applied(self) -> np.ndarray:
        """The torques [N m] / forces [N] the drives applied to the plant in the last
        physics period (model order, 0 for joints without a drive).  # (nv,)"""
        return self._tau

    def _trigger(self, event: Injection) -> None:
        if event.kind in ("bus-error", "error-burst"):
            n = 1 if event.kind == "bus-error" else 2 * self.config.error_burst
            for _ in range(n):
                self.bus.send(can.Message(is_error_frame=True, arbitration_id=0, data=b""))
            return
        drive = self.drive(event.node)
        if event.kind == "fault":
            drive.set_fault(EMCY_DRIVE_FAULT)
        elif event.kind == "emcy" and drive.alive:
            drive.local.emcy.send(EMCY_TEMPERATURE, 0x08)  # a warning: no fault state
        elif event.kind == "node-timeout":
            drive.go_silent()
        elif event.kind == "heartbeat":
            drive.heartbeat_on = False

    def drive(self, node_id: int) -> TwinDrive:
        """The simulated node with ``node_id``."""
        for d in self.drives:
            if d.node.node_id == node_id:
                return d
        raise BackendError(
            f"no twin node {node_id}; nodes are {[d.node.node_id for d in self.drives]}"
        )

    def states(self) -> dict[int, ds402.State]:
        """CiA 402 state of every drive node."""
        return {d.node.node_id: d.state for d in self.drives if d.node.is_drive}

    def close(self) -> None:
        """Stop the threads, leave the bus, close the plant. Idempotent."""
        self.stop_serving()
        self.stop_thread()
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None  # type: ignore[assignment]
        if self.peer_bus is not None:  # the master's end, if it never took it
            self.peer_bus.shutdown()
            self.peer_bus = None
        self.plant.close()

    def __repr__(self) -> str:
        drives = sum(1 for n in self.nodes if n.is_drive)
        return (
            f"CanTwin({len(self.nodes)} nodes, {drives} drives, channel {self.config.channel!r}, "
            f"drop={self.drop:g})"
        )
