"""``CanPlant``: the :class:`~flexauto.backends.base.Plant` interface over CiA 402 drives.

A controller runs unchanged on ``MujocoPlant`` or ``CanPlant``. Opening the plant connects,
checks the bus-load budget, discovers the modules (refusing a different assembly), reads
limits, maps PDOs, starts NMT and enables the drives, all before the first SYNC. Each
:meth:`advance` sends one receive PDO per drive (commands clamped before they are encoded),
then SYNC; the drives answer with their transmit PDO. Supervision after every cycle: drive
fault bit, EMCY, heartbeat age, consecutive missed PDOs, SYNC overrun, bus errors; any of
them triggers a safe stop (quick stop on braked drives, holding torque on the others) and
raises :class:`~flexauto.backends.can.faults.CanFault` (exit code 4).

Velocities are the backward difference of the 0.001 deg positions over the SYNC period (the
transmit PDO carries statusword, position and, when ``torque_actual`` is set, torque; a
velocity PDO would not fit the 1 Mbit/s budget of six axes at 500 Hz). In a position mode
the controller's torques are never sent, so the plant records what the drives apply
(:mod:`~flexauto.backends.can.applied`: 0x6077 where mapped, else the twin's drive model,
else nothing) for the run's torque rules (:meth:`drive_torque`). Passive joints
without a drive (the pen's slide) are not measured on the bus and read as their rest
position. A gripper's fingers are served by one tool node (see ``layout``).

During cyclic operation the master is single-threaded: it receives on the calling thread
while it waits for the PDOs of a cycle and for the next SYNC deadline (monotonic clock), so
no receive thread competes with the controller. A real-time twin runs on its own thread in
this process; while such a plant is open the interpreter's thread switch interval is 1 ms
(restored by :meth:`close`), so the twin waits at most that long for the GIL. In real time
the garbage collector is off while the plant is open (a full collection over a long run's
log takes tens of milliseconds); :meth:`close` turns it back on.
"""

from __future__ import annotations

import gc
import logging
import sys

import can
import canopen
import numpy as np
import numpy.typing as npt

from flexauto.assembly.assembly import Assembly
from flexauto.backends.base import JointState, Plant
from flexauto.backends.can import ds402
from flexauto.backends.can.applied import AppliedTorque, DriveTorque
from flexauto.backends.can.bus import FastNetwork, connect_network
from flexauto.backends.can.busload import check_busload
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.cyclic import Cyclic
from flexauto.backends.can.discovery import (
    check_plan,
    discover,
    discover_drives,
    modules_from_drives,
    modules_from_nodes,
)
from flexauto.backends.can.drive_identity import drive_identities
from flexauto.backends.can.inject import Injection
from flexauto.backends.can.layout import (
    AxisLimits,
    BusNode,
    bus_layout,
    chosen_mode,
    layout_busload,
    node_pdos,
)
from flexauto.backends.can.objects import DrivePlan, check_objects, skipped_lines
from flexauto.backends.can.od import build_od
from flexauto.backends.can.profile import MODE_NAMES, load_profiles
from flexauto.backends.can.setup import (
    configure_drive,
    configure_profile_drive,
    enable_drive,
    read_limits,
    read_modes,
    read_position,
    read_profile_limits,
    start_all,
)
from flexauto.backends.can.twin import CanTwin
from flexauto.errors import BackendError
from flexauto.modules.library import ModuleLibrary

__all__ = ["CanPlant"]

_log = logging.getLogger(__name__)
REALTIME_SWITCH_INTERVAL = 0.001  # [s] bounds the twin thread's wait for the GIL (default 5)


class _BusErrors(can.Listener):
    """Collects error frames (canopen's own listener drops them)."""

    def __init__(self) -> None:
        self.count = 0

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.count += 1


class CanPlant(Plant):
    """Joint torques in, encoder positions out, over CAN (twin or hardware).

    Args:
        assembly: The planned assembly (discovery must find exactly this).
        config: Bus configuration.
        twin: The CAN twin on the same virtual channel (None: real drives).
        realtime: Pace SYNC from the wall clock (always for hardware); else lock-step.
        inject: Master-side injections (``overrun@T``).
        library: Module library for discovery (default: the planned assembly's modules,
            then the shipped ``modules_xml/``).
        enable: False: connect, discover and configure only (``--dry-run``).
        speed_scale: Factor (0, 1] on every velocity limit the commands are clamped to
            (hardware starts at 0.25).
    """

    def __init__(
        self,
        assembly: Assembly,
        config: CanConfig,
        *,
        twin: CanTwin | None = None,
        realtime: bool = False,
        inject: tuple[Injection, ...] = (),
        library: ModuleLibrary | None = None,
        enable: bool = True,
        speed_scale: float = 1.0,
    ) -> None:
        if not 0.0 < speed_scale <= 1.0:
            raise BackendError(f"speed scale {speed_scale} must be in (0, 1]")
        self.speed_scale = speed_scale
        self.assembly, self.config, self.twin = assembly, config, twin
        self.realtime = realtime or twin is None
        profiles = load_profiles(config.profiles) if config.uses_profiles else None
        self.expected = (  # what each joint module's drives must report (0x1018)
            drive_identities(assembly.modules, profiles, config.drives) if profiles else {}
        )
        self.nodes = bus_layout(assembly, config.node_ids, profiles, config.source, self.expected)
        self.drives = tuple(n for n in self.nodes if n.is_drive)
        self.mode = chosen_mode(self.drives, config.mode_number, config.source)
        self.plans = self._check_objects(self.mode)  # before any bus traffic
        self.busload = check_busload(layout_busload(self.nodes, config, self.mode))
        _log.info("%s", self.busload.summary())
        self.joint_names = tuple(info.name for info in assembly.joints)
        self.control_period = config.period
        self._closed = False
        self._twin_torque = False  # position mode: the applied torques from the twin's model
        self._applied: AppliedTorque | None = None  # position mode, enabled: their record
        self._switch_interval: float | None = None
        self._gc_was_enabled: bool | None = None
        self.bus_errors = _BusErrors()
        self.network = FastNetwork()
        self.network.listeners.append(self.bus_errors)  # type: ignore[arg-type]
        if twin is not None and twin.peer_bus is not None:
            self.network.bus = twin.peer_bus  # in-process pair: connect() starts the notifier
        connect_network(self.network, config, "; no drive was enabled")
        try:
            if twin is not None:
                twin.start_thread()
            node_ids = list(dict.fromkeys(n.node_id for n in self.nodes))  # bus order, unique
            # the planned modules first (a module database's, e.g. the IMPROV kit's, are
            # not in the shipped library), then the shipped ones a different bus may have
            shipped = ModuleLibrary.from_folder()
            lib = library or {
                **{m.name: m for m in assembly.modules},
                **{n: shipped[n] for n in shipped if n not in assembly.names},
            }
            if profiles is None:
                self.identities = discover(self.network, node_ids, config.sdo_timeout)
                self.discovered = modules_from_nodes(self.identities, lib)
            else:
                self.identities = discover_drives(self.network, node_ids, config.sdo_timeout)
                self.discovered = modules_from_drives(
                    self.identities, assembly.modules, self.expected
                )
            check_plan(assembly, [name for name, _ in self.discovered])
            self.enabled = False
            self.remotes = self._remotes()
            if profiles is not None:
                self._choose_mode()
            if enable:
                self._bring_up(inject)
        except BaseException:
            self.close()
            raise

    def _check_objects(self, mode: int) -> dict[int, DrivePlan]:
        """Every drive's dictionary has what ``mode`` needs (raises naming what is not)."""
        plans = {}
        for d in self.drives:
            if d.slot or d.is_tool:
                continue
            if d.profile is not None:
                plans[d.node_id] = check_objects(d.profile.od, d.node_id, d.profile.file.name, mode)
            else:
                plans[d.node_id] = check_objects(
                    build_od(d.identity), d.node_id, "<built-in>", mode
                )
        return plans

    def _remotes(self) -> dict[int, canopen.RemoteNode]:
        remotes: dict[int, canopen.RemoteNode] = {}
        for n in self.nodes:
            if n.node_id in remotes:
                continue  # a tool node serves several axes
            od = n.profile.od_for(n.node_id) if n.profile is not None else build_od(n.identity)
            node = canopen.RemoteNode(n.node_id, od)
            self.network.add_node(node)  # replaces the discovery probe
            node.sdo.RESPONSE_TIMEOUT = self.config.sdo_timeout
            remotes[n.node_id] = node
        return remotes

    def _choose_mode(self) -> None:
        """The mode from what each drive reports in 0x6502 (SDO reads only)."""
        reported = {
            d.node_id: read_modes(self.remotes[d.node_id], d, self.plans[d.node_id])
            for d in self.drives
        }
        mode = chosen_mode(self.drives, self.config.mode_number, self.config.source, reported)
        if mode != self.mode:
            self.mode = mode
            self.plans = self._check_objects(mode)
            self.busload = check_busload(layout_busload(self.nodes, self.config, mode))

    @property
    def skipped(self) -> list[str]:
        """Optional objects some drives lack (each line once)."""
        return skipped_lines(list(self.plans.values()))

    @property
    def mode_name(self) -> str:
        """The cyclic mode in words."""
        return MODE_NAMES[self.mode]

    @property
    def position_mode(self) -> bool:
        """Whether the drives close the position loop (modes 7, 8): the master streams the
        controller's joint reference instead of its torques."""
        return self.mode != ds402.MODE_CST

    def _bring_up(self, inject: tuple[Injection, ...]) -> None:
        """Configure every node, start and enable the drives, enter cyclic operation."""
        cfg = self.config
        remotes = self.remotes
        for line in self.skipped:
            _log.info("%s", line)  # the CLI prints them once; run.json lists them
        for n in self.nodes:
            if not n.is_drive:
                remotes[n.node_id].sdo[0x1017].raw = cfg.heartbeat_ms
        limits, q0 = self._configure_drives()
        start_all(self.network, list(remotes), 10 * cfg.sdo_timeout)
        for d in self.drives:
            if d.slot == 0:
                enable_drive(remotes[d.node_id], d.node_id, 10 * cfg.sdo_timeout)
        self.cyclic = Cyclic(self, limits, q0, inject)
        self._applied = self._applied_record()
        self._enter_cyclic()
        self.enabled = True

    def _applied_record(self) -> AppliedTorque | None:
        """Position mode: where the torque each drive applies comes from (None: torque mode,
        or nowhere: ``torque_unjudged`` says why)."""
        if not self.position_mode:
            return None
        n = len(self.joint_names)
        axes = [(i, d) for i, d in enumerate(self.drives) if not d.is_tool]
        step = np.zeros(n)
        for i, d in axes:
            assert d.units is not None
            step[self.cyclic.idx[i]] = d.units.torque_unit
        if all(self.cyclic._torque_at[d.node_id] is not None for _, d in axes):
            return AppliedTorque(n, "0x6077 torque actual in each drive's transmit PDO", step)
        if self.twin is not None:
            self._twin_torque = True
            return AppliedTorque(
                n,
                "the twin's drive model, what its drives apply to the simulation (the "
                "transmit PDOs do not map 0x6077 torque actual: on real drives this layout "
                "leaves the torque rules unapplied)",
                np.zeros(n),
            )
        return None

    @property
    def torque_unjudged(self) -> str:
        """Why a run on this plant cannot judge the torques the drives apply (empty: it
        can, or the commanded torques are what they apply: torque mode)."""
        if not self.position_mode or self._applied is not None:
            return ""
        return (
            f"the drives close their own position loop (mode {self.mode}) and their transmit "
            "PDOs do not map 0x6077 torque actual (torque_actual = false, or the dictionary "
            f"cannot map it; config {self.config.source}), so the torque they apply is not known"
        )

    @property
    def applied_source(self) -> str:
        """Where the applied torques come from (empty: torque mode, or not known)."""
        return self._applied.source if self._applied is not None else ""

    def drive_torque(self, ticks: int) -> DriveTorque | None:
        """What a run's torque rules judge: None in torque mode (the controller's torques
        are what the drives apply); in a position mode the torque each drive reported it
        applied in each of the first ``ticks`` cycles, or none and why.  # (ticks, nv)"""
        if not self.position_mode:
            return None
        if self._applied is None:
            return DriveTorque(None, self.torque_unjudged, np.zeros(len(self.joint_names)))
        return self._applied.rows(ticks)

    def _record_applied(self) -> None:
        """This cycle's applied torques into the record (position mode)."""
        rec = self._applied
        if rec is None:
            return
        if self._twin_torque and self.twin is not None:
            rec.add(self.twin.applied)
            return
        row = np.zeros(len(self.joint_names))
        row[self.cyclic.idx] = self.cyclic.tau  # tool nodes apply the commanded forces
        for i, d in enumerate(self.drives):
            if not d.is_tool:
                row[self.cyclic.idx[i]] = self.cyclic.tau_actual[self.cyclic.idx[i]]
        rec.add(row)

    def _configure_drives(self) -> tuple[list[AxisLimits], np.ndarray]:
        """Per drive axis, in bus order: read its limits and position, configure its node
        (PDOs, heartbeat, mode) once. Returns the limits (drive order) and the start
        position (model order; passive joints at their upper limit)."""
        limits, q0 = [], np.zeros(len(self.joint_names))
        for i, info in enumerate(self.assembly.joints):
            if info.joint.passive:
                q0[i] = info.joint.upper
        for d in self.drives:
            node = self.remotes[d.node_id]
            plan = self.plans.get(d.node_id)
            if d.profile is not None and plan is not None:
                limits.append(read_profile_limits(node, d, plan))
            else:
                limits.append(read_limits(node, d))
            assert d.joint_index is not None
            q0[d.joint_index] = read_position(node, d)
            if d.slot == 0:
                self._configure_node(node, d, plan)
        return limits, q0

    def _configure_node(self, node: canopen.RemoteNode, d: BusNode, plan: DrivePlan | None) -> None:
        """PDO mapping, heartbeats and mode of one drive or tool node."""
        cfg, mode = self.config, self.mode
        if d.profile is not None and plan is not None:
            configure_profile_drive(
                node,
                d,
                plan,
                node_pdos(d, cfg, mode),
                heartbeat_ms=cfg.heartbeat_ms,
                master_id=cfg.master_id,
                consumer_ms=cfg.consumer_ms,
                period=cfg.period,
            )
        else:
            configure_drive(node, *node_pdos(d, cfg, mode), mode, cfg.heartbeat_ms)
            if not d.is_tool:
                node.sdo.download(
                    0x1016, 1, (cfg.master_id << 16 | cfg.consumer_ms).to_bytes(4, "little")
                )

    def _enter_cyclic(self) -> None:
        """Real time: no GIL switches or collector pauses to speak of; lock-step: the twin
        back to pumping; the cyclic loop receives on the calling thread."""
        if self.realtime:
            if self.twin is not None:  # twin thread and control loop share a GIL
                self._switch_interval = sys.getswitchinterval()
                sys.setswitchinterval(REALTIME_SWITCH_INTERVAL)
            gc.collect()  # no collector pauses (tens of ms with large logs) during the run
            gc.freeze()
            self._gc_was_enabled = gc.isenabled()
            gc.disable()
        if not self.realtime and self.twin is not None:
            self.twin.stop_thread()
        if self.network.notifier is not None:  # the cyclic loop receives on its own thread
            self.network.notifier.stop(2.0)
            self.network.notifier = None

    # -- the Plant interface ----------------------------------------------------------------
    def read(self) -> JointState:
        """The joint state from the last transmit PDOs (model order)."""
        return self.cyclic.read()

    def apply(self, tau: npt.ArrayLike) -> None:
        """Set the torques sent with the next SYNC (clamped there, before encoding)."""
        self.cyclic.command(np.asarray(tau, dtype=float))

    def true_state(self) -> JointState:
        """Lock-step twin: the simulator's exact state; else the bus reading."""
        if self.twin is not None and not self.realtime:
            return self.twin.plant.true_state()
        return self.read()

    def mark_task_start(self) -> None:
        """Forwarded to the twin's simulation (scheduled disturbances start here)."""
        if self.twin is not None:
            self.twin.plant.mark_task_start()

    def observe(self) -> dict[str, np.ndarray]:
        """On the twin: what its simulation measures (tcp pose, contact force ...); the bus
        itself carries none of it, so on hardware this is empty."""
        return self.twin.plant.observe() if self.twin is not None else {}

    def set_position_target(self, q: npt.ArrayLike) -> None:
        """Position mode: joint targets (model order) for 0x607A / 0x60C1:1 (built-in
        dictionaries: the torques of :meth:`apply` go to 0x60B2)."""
        self.cyclic.position_target = np.asarray(q, dtype=float).copy()

    def follow_reference(self, q: npt.ArrayLike) -> None:
        """The controller's joint reference (model order): streamed as position targets in
        a position mode (modes 7, 8); ignored in torque mode."""
        if self.position_mode and getattr(self, "enabled", False):
            self.set_position_target(q)

    def advance(self) -> None:
        """One cycle: receive PDOs, SYNC, transmit PDOs, supervision.

        Raises:
            CanFault: A fault was detected; the safe stop is done.
        """
        try:
            self.cyclic.cycle()
        finally:
            self._record_applied()

    def info(self) -> dict[str, object]:
        """Summary for ``run.json``: bus load, config, discovered modules, statistics."""
        out: dict[str, object] = {
            "busload": self.busload.to_dict(),
            "config": self.config.to_dict(),
            "discovered": [[name, list(ids)] for name, ids in self.discovered],
            "mode": "realtime" if self.realtime else "lockstep",
            "drive_mode": self.mode,
            "drive_mode_name": self.mode_name,
            "control": (
                "joint reference streamed, drives close the position loop"
                if self.position_mode
                else "joint torques from the passivity-based controller"
            ),
            "profiles": {str(d.node_id): d.profile.where() for d in self.drives if d.profile},
            "drives": dict(self.config.profiles),
            "drive_identity": {
                name: {"expected": e.text(), "from": e.source, "line": e.line}
                for name, e in self.expected.items()
            },
            "declared_sequence": self.config.sequence,
            "skipped_objects": self.skipped,
        }
        if self.enabled:
            out["stats"] = self.cyclic.stats()
            if self.cyclic.stop is not None:
                out["stop"] = self.cyclic.stop
        return out

    def run_info(self) -> dict[str, object]:
        """What ``run.json`` says of this backend: its name, the drive mode and the bus."""
        return {
            "backend": "can-twin" if self.twin is not None else "can",
            "can": self.info(),
        }

    def close(self) -> None:
        """Quick stop every enabled drive, leave the bus, close an owned twin. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if getattr(self, "enabled", False):
            self.cyclic.shutdown()
        if self.network.notifier is not None:
            self.network.notifier.stop(2.0)
            self.network.notifier = None
        if self.network.bus is not None:
            self.network.bus.shutdown()
        self.network.bus = None
        if self.twin is not None:
            self.twin.close()
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
        if self._gc_was_enabled is not None:
            gc.unfreeze()
            if self._gc_was_enabled:
                gc.enable()

    def __repr__(self) -> str:
        how = "realtime" if self.realtime else "lock-step"
        where = "twin" if self.twin is not None else self.config.interface
        return (
            f"CanPlant({self.assembly.sequence!r}, {len(self.drives)} drives, {where}, {how}, "
            f"{self.busload.summary()})"
        )
