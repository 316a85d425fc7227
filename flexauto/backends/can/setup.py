"""Bringing drives up before cyclic operation: parameters, PDO mapping, NMT, CiA 402.

Everything here uses SDO and runs before the first SYNC (SDO during cyclic operation would
delay PDOs). Order per the drive profile: read parameters, write heartbeat time and mode,
remap PDOs (canopen disables the PDO and clears mapping sub-index 0 before writing the new
entries), NMT OPERATIONAL for all nodes, then the state machine shutdown -> switch on ->
enable operation; after a fault reset the statusword is read back to confirm.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import canopen

from flexauto.backends.can import ds402
from flexauto.backends.can.layout import AxisLimits, BusNode
from flexauto.backends.can.objects import DrivePlan
from flexauto.backends.can.pdo import PdoLayout
from flexauto.backends.can.profile import modes_from_bits
from flexauto.errors import BackendError

__all__ = [
    "configure_drive",
    "configure_profile_drive",
    "enable_drive",
    "read_limits",
    "read_modes",
    "read_position",
    "read_profile_limits",
    "start_all",
]


def _up(node: canopen.RemoteNode, index: int, sub: int = 0, signed: bool = False) -> int:
    return int.from_bytes(node.sdo.upload(index, sub), "little", signed=signed)


def read_limits(node: canopen.RemoteNode, bus_node: BusNode) -> AxisLimits:
    """The drive's own limits (0x607D, 0x607F, 0x6072) intersected with the module data.

    A tool node's parameter objects describe each of its (identical) finger axes.
    """
    u, lim = bus_node.units, bus_node.limits
    assert u is not None and lim is not None
    rated = _up(node, 0x6076) / 1000.0
    if abs(rated - u.rated_torque) > 1e-3 * max(1.0, u.rated_torque):
        raise BackendError(
            f"node {bus_node.node_id}: rated torque 0x6076 = {rated:g} differs from the module "
            f"data's {u.rated_torque:g} of {bus_node.module}"
        )
    lo = u.ticks_to_position(_up(node, 0x607D, 1, signed=True))
    hi = u.ticks_to_position(_up(node, 0x607D, 2, signed=True))
    vmax = u.ticks_to_velocity(_up(node, 0x607F)) or lim.velocity
    tmax = u.permille_to_torque(_up(node, 0x6072)) or lim.torque
    if hi <= lo:  # drive without software limits
        lo, hi = lim.lower, lim.upper
    return AxisLimits(
        max(lo, lim.lower), min(hi, lim.upper), min(vmax, lim.velocity), min(tmax, lim.torque)
    )


def read_position(node: canopen.RemoteNode, bus_node: BusNode) -> float:
    """The axis position now [rad] or [m] (0x6064; a tool node's axis: 0x2110)."""
    u = bus_node.units
    assert u is not None
    if bus_node.is_tool:
        return u.ticks_to_position(_up(node, 0x2110, bus_node.slot + 1, signed=True))
    return u.ticks_to_position(_up(node, 0x6064, signed=True))


def _map_pdo(
    sdo: canopen.sdo.SdoClient, com: int, mapping: int, cob: int, entries: Sequence[int]
) -> None:
    """Remap one PDO: disable it, clear sub-index 0, write the entries, set the count, make it
    synchronous (every SYNC) and enable it on ``cob``."""
    sdo.download(com, 1, (cob | 0x8000_0000).to_bytes(4, "little"))
    sdo.download(mapping, 0, b"\x00")
    for sub, entry in enumerate(entries, start=1):
        sdo.download(mapping, sub, entry.to_bytes(4, "little"))
    sdo.download(mapping, 0, bytes([len(entries)]))
    sdo.download(com, 2, b"\x01")
    sdo.download(com, 1, cob.to_bytes(4, "little"))


def configure_drive(
    node: canopen.RemoteNode, rpdo: PdoLayout, tpdo: PdoLayout, mode: int, heartbeat_ms: int
) -> None:
    """Heartbeat, mode, and PDO 1 each way mapped (PDOs 2..4 disabled).

    Written entry by entry: canopen's ``PdoMap.save`` iterates the mapping array by its
    remote count, which is 0 right after the clear, and would write no entries.
    """
    assert node.id is not None
    nid = node.id
    sdo = node.sdo
    sdo.download(0x1017, 0, heartbeat_ms.to_bytes(2, "little"))
    sdo.download(0x6060, 0, mode.to_bytes(1, "little", signed=True))
    for com, mapping, layout, base in (
        (0x1400, 0x1600, rpdo, 0x200),
        (0x1800, 0x1A00, tpdo, 0x180),
    ):
        _map_pdo(sdo, com, mapping, base + nid, layout.entries)
        for k in (1, 2, 3):
            other = (base + 0x100 * k + nid) | 0x8000_0000
            sdo.download(com + k, 1, other.to_bytes(4, "little"))


def start_all(network: canopen.Network, node_ids: list[int], timeout: float) -> None:
    """NMT start (broadcast) and wait until every node's heartbeat says OPERATIONAL."""
    network.nmt.state = "OPERATIONAL"
    deadline = time.monotonic() + timeout
    for nid in node_ids:
        nmt = network.nodes[nid].nmt
        while nmt.state != "OPERATIONAL":
            if time.monotonic() > deadline:
                raise BackendError(
                    f"node {nid} did not report NMT OPERATIONAL within {timeout:g} s "
                    f"(state {nmt.state})"
                )
            time.sleep(0.002)


def enable_drive(node: canopen.RemoteNode, node_id: int, timeout: float) -> ds402.State:
    """Walk the CiA 402 state machine to OPERATION ENABLED over SDO (reset a fault once).

    Raises:
        BackendError: The drive stays in FAULT after one reset, or does not get there.
    """
    cw_prev = 0
    resets = 0
    deadline = time.monotonic() + timeout
    while True:
        state = ds402.decode_statusword(_up(node, 0x6041))
        if state is ds402.State.OPERATION_ENABLED:
            return state
        if state is ds402.State.FAULT and not cw_prev & 0x80:
            resets += 1
            if resets > 2:
                raise BackendError(f"node {node_id} stays in FAULT after a fault reset")
        if time.monotonic() > deadline:
            raise BackendError(f"node {node_id} did not reach OPERATION ENABLED (now {state})")
        cw = ds402.next_controlword(state, cw_prev)
        if cw is None:
            time.sleep(0.002)
            continue
        node.sdo[0x6040].raw = cw
        cw_prev = cw


def read_modes(node: canopen.RemoteNode, bus_node: BusNode, plan: DrivePlan) -> tuple[int, ...]:
    """The modes the drive reports in 0x6502 (its profile's where the object is missing)."""
    assert bus_node.profile is not None
    if plan.has_skipped(0x6502):
        return bus_node.profile.modes
    return modes_from_bits(_up(node, 0x6502))


def read_profile_limits(node: canopen.RemoteNode, bus_node: BusNode, plan: DrivePlan) -> AxisLimits:
    """The limits of a profile drive: 0x6076 / 0x607D / 0x607F / 0x6072 where the
    dictionary has them, intersected with the module data; the module data elsewhere.

    Raises:
        BackendError: The drive's rated torque differs from the module data's.
    """
    u, lim = bus_node.units, bus_node.limits
    assert u is not None and lim is not None
    lo, hi, vmax, tmax = lim.lower, lim.upper, lim.velocity, lim.torque
    if not plan.has_skipped(0x6076):
        rated = _up(node, 0x6076) / 1000.0 * (bus_node.profile.gear if bus_node.profile else 1)
        if rated and abs(rated - u.rated_torque) > 2e-3 * max(1.0, u.rated_torque):
            raise BackendError(
                f"node {bus_node.node_id}: rated torque 0x6076 = {rated:g} N m at the joint "
                f"differs from the module data's {u.rated_torque:g} of {bus_node.module}"
            )
    if not plan.has_skipped(0x607D):
        a = u.ticks_to_position(_up(node, 0x607D, 1, signed=True))
        b = u.ticks_to_position(_up(node, 0x607D, 2, signed=True))
        if b > a:
            lo, hi = max(a, lo), min(b, hi)
    if not plan.has_skipped(0x607F):
        vmax = min(vmax, u.ticks_to_velocity(_up(node, 0x607F)) or vmax)
    if not plan.has_skipped(0x6072):
        tmax = min(tmax, u.permille_to_torque(_up(node, 0x6072)) or tmax)
    return AxisLimits(lo, hi, vmax, tmax)


def configure_profile_drive(
    node: canopen.RemoteNode,
    bus_node: BusNode,
    plan: DrivePlan,
    pdos: tuple[PdoLayout, PdoLayout],
    *,
    heartbeat_ms: int,
    master_id: int,
    consumer_ms: int,
    period: float,
) -> None:
    """Heartbeat, master-loss reaction, mode, interpolation period and PDO 1 each way (the
    drive's other PDOs disabled), writing only objects its dictionary has."""
    assert node.id is not None and bus_node.profile is not None
    nid, sdo = node.id, node.sdo
    if not plan.has_skipped(0x1017):
        sdo.download(0x1017, 0, heartbeat_ms.to_bytes(2, "little"))
    if not plan.has_skipped(0x1016):
        sdo.download(0x1016, 1, (master_id << 16 | consumer_ms).to_bytes(4, "little"))
    if not plan.has_skipped(0x6007):
        sdo.download(0x6007, 0, (1).to_bytes(2, "little", signed=True))  # fault on loss
    sdo.download(0x6060, 0, plan.mode.to_bytes(1, "little", signed=True))
    if plan.mode == 7 and not plan.has_skipped(0x60C2):
        ms = round(period * 1000)
        sdo.download(0x60C2, 1, ms.to_bytes(1, "little"))
        sdo.download(0x60C2, 2, (-3).to_bytes(1, "little", signed=True))
    n_pdo = (bus_node.profile.n_rpdo, bus_node.profile.n_tpdo)
    for (com, mapping, base), layout, count in zip(
        ((0x1400, 0x1600, 0x200), (0x1800, 0x1A00, 0x180)), pdos, n_pdo, strict=True
    ):
        _map_pdo(sdo, com, mapping, base + nid, layout.entries)
        for k in range(1, count):
            current = int.from_bytes(sdo.upload(com + k, 1), "little")
            sdo.download(com + k, 1, (current | 0x8000_0000).to_bytes(4, "little"))
