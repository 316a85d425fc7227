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
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import canopen
from canopen.objectdictionary import ODVariable
from canopen.sdo import SdoAbortedError

from flexauto.backends.base import JointState
from flexauto.backends.can import ds402
from flexauto.backends.can.layout import BusNode
from flexauto.backends.can.od import N_PDO
from flexauto.backends.can.pdo import Key, PdoLayout
from flexauto.backends.can.profile import has_object

if TYPE_CHECKING:
    from flexauto.backends.can.twin import CanTwin

__all__ = ["TwinDrive"]

NMT_OPERATIONAL = 5
NMT_PRE_OPERATIONAL = 127
HOLD_STIFFNESS = 40.0  # drive-internal position loop and holding: kp = 40 x peak [N m/rad]
HOLD_DAMPING = 2.0  # kd = 2 x peak [N m s/rad]
POSITION_INTEGRAL = 8.0  # ki = 8 x kp [N m/(rad s)]: the position loop's integrator
EMCY_COMM_LOSS = 0x8130  # heartbeat (life guard) error
SW_FOLLOWING = 0x1000  # statusword bit 12: ip mode active / target followed
CW_IP_ENABLE = 0x0010  # controlword bit 4 in mode 7: enable interpolation
COMM_LOSS_ACTIONS = {0: "none", 1: "fault", 2: "disable-voltage", 3: "quick-stop"}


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
        if len(data) >= 4 and data[0] & 0xE0 in (0x20, 0x40):  # initiate download / upload
            index = int.from_bytes(bytes(data[1:3]), "little")
            self.twin.sdo_requests.append((self.node.node_id, index, data[3]))
        if self.twin.cycles:
            self.twin.sdo_during_cyclic += 1  # drives answer, but PDO timing suffers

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

    def _value(self, key: Key) -> int | None:
        """Live value of a mapped or SDO-read object."""
        index, sub = key
        if index == 0x6041:
            return self.statusword()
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
            self.set_mode(int.from_bytes(data, "little", signed=True))
        elif index == 0x1017:
            self.heartbeat_ms = int.from_bytes(data, "little")
        elif index == 0x1016 and subindex:
            self._set_consumer(subindex, int.from_bytes(data, "little"))
        elif (index == 0x60C1 and subindex == 1) or index == 0x607A:
            self._set_setpoint(int.from_bytes(data, "little", signed=True))
        elif any(index in r for r in self._pdo_objects):
            self._check_remap(index, subindex, data)
            self._dirty = True

    def set_mode(self, mode: int) -> None:
        """Mode of operation (0x6060); one 0x6502 does not list is refused (0x06090030)."""
        if mode and mode not in self.modes and self.node.is_drive:
            raise SdoAbortedError(0x06090030)
        if mode != self.mode:
            self.setpoint = self._setpoint_prev = self._ip = None
        self.mode = mode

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

    def _set_setpoint(self, ticks: int) -> None:
        """A new setpoint: the drive interpolates linearly to it over the interpolation
        period (0x60C2, else the SYNC period), from where its target is now."""
        u = self.node.units
        if u is None:
            return
        sp = u.ticks_to_position(ticks)
        if sp == self.setpoint:
            return
        start = self._interpolated(self.twin.now())
        self._ip = (start if start is not None else sp, sp, self.twin.now(), self._ip_period())
        self.setpoint = sp

    def _ip_period(self) -> float:
        """Interpolation period [s]: 0x60C2 value x 10^index where present, else SYNC's."""
        od = self.local.object_dictionary
        if has_object(od, 0x60C2, 2):
            try:
                value = self.local.get_data(0x60C2, 1)[0]
                index = int.from_bytes(self.local.get_data(0x60C2, 2), "little", signed=True)
            except SdoAbortedError:
                value = 0
            if value:
                return float(value * 10.0**index)
        return self.twin.config.period

    def _interpolated(self, t: float) -> float | None:
        """The interpolated target at twin time ``t`` (None before the first setpoint)."""
        if self._ip is None:
            return None
        start, end, t0, period = self._ip
        frac = min(1.0, max(0.0, (t - t0) / period)) if period > 0 else 1.0
        return start + (end - start) * frac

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

    def _check_remap(self, index: int, subindex: int, data: bytes) -> None:
        """Refuse mapping changes as drives do: entries only while sub-index 0 is 0 and the
        PDO is disabled (COB-ID bit 31 set), abort 0x06040043 otherwise; an entry naming a
        missing object 0x06020000, an unmappable one 0x06040041; more than 64 bits
        0x06040042."""
        mapping = index in self._pdo_objects[1] or index in self._pdo_objects[3]
        if not mapping or (subindex == 0 and data == b"\x00"):
            return
        cob = int.from_bytes(self.local.get_data(index - 0x200, 1), "little")
        count = self.local.get_data(index, 0)[0]
        if not cob & 0x8000_0000 or (subindex and count):
            self.twin.remap_refusals += 1
            raise SdoAbortedError(0x06040043)
        od = self.local.object_dictionary
        value = int.from_bytes(data, "little")
        if subindex and value >> 16:
            obj_index, obj_sub = value >> 16, value >> 8 & 0xFF
            if not has_object(od, obj_index, obj_sub):
                self.twin.remap_refusals += 1
                raise SdoAbortedError(0x06020000)
            obj = od[obj_index]
            var = obj if isinstance(obj, ODVariable) else obj[obj_sub]
            if not var.pdo_mappable:
                self.twin.remap_refusals += 1
                raise SdoAbortedError(0x06040041)
        if subindex == 0 and value:
            bits = sum(
                int.from_bytes(self.local.get_data(index, s), "little") & 0xFF
                for s in range(1, value + 1)
            )
            if bits > 64:
                self.twin.remap_refusals += 1
                raise SdoAbortedError(0x06040042)

    # -- state machine ----------------------------------------------------------------------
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
        elif self.state is S.OPERATION_ENABLED and self.node.profile and self.mode in (7, 8):
            tau = self._position_loop(slot, q, qd, kp, kd)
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

    def _position_loop(self, slot: int, q: float, qd: float, kp: float, kd: float) -> float:
        """The drive's own loop in modes 7 and 8: PID on position, setpoint velocity as
        feed-forward; without a setpoint (or, in mode 7, bit 4 clear) it holds."""
        hold = self.hold_q[slot]
        if hold is None:
            hold = self.hold_q[slot] = q
        dt = self.twin.config.period
        # the target at the end of this physics step, interpolated between setpoints
        ip = self._interpolated(self.twin.now() + dt) if self.following() else None
        target = ip if ip is not None else hold
        prev = self._setpoint_prev if self._setpoint_prev is not None else target
        v_ff = (target - prev) / dt
        self._setpoint_prev = target
        self.hold_q[slot] = target
        e = target - q
        ki = POSITION_INTEGRAL * kp
        limit = self.axes[slot].limits
        peak = limit.torque if limit else 1.0
        self.integral[slot] = max(-peak / ki, min(peak / ki, self.integral[slot] + e * dt))
        return kp * e + kd * (v_ff - qd) + ki * self.integral[slot]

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
