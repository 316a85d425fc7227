"""Module discovery: read every node's identity over SDO and rebuild the assembly.

Runs before any drive is enabled (no SDO traffic during cyclic operation). Each node
reports 0x1000 device type, 0x1018 identity, 0x2000 module type ID, 0x2001 axis index,
0x2002 axis count and 0x2003 axes on the node; the drive axes of one module are consecutive
nodes with the module's serial number (a tool node serves all of its module's axes), every
other module has one identity-only node. Modules are matched to the library
by type ID, vendor ID and product code.

With drive profiles (``[drives]`` of the config, real devices) only CiA 301 objects are read:
0x1000 and 0x1018 (vendor, product, revision, serial) - the vendor's 0x2000.. objects mean
something else on a PowerBall. Consecutive nodes whose vendor and product code are a joint
module's make that module (as many nodes as it has drives); the modules without a node
(base, links, tools without electronics) come from the declared sequence (``[assembly]``).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence

import canopen

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can.od import DEVICE_TYPE_DRIVE, NodeIdentity, build_od
from flexauto.errors import BackendError
from flexauto.modules.library import ModuleLibrary

__all__ = [
    "AssemblyMismatch",
    "check_plan",
    "discover",
    "discover_drives",
    "modules_from_drives",
    "modules_from_nodes",
    "read_identity",
]

_PROBE_OD = build_od(NodeIdentity(1, DEVICE_TYPE_DRIVE, 0, 0, 0, 0, 0, 0, 0))


class AssemblyMismatch(BackendError):  # noqa: N818
    """The modules on the bus are not the planned assembly; drives stay disabled."""


def read_identity(network: canopen.Network, node_id: int, timeout: float) -> NodeIdentity:
    """Read one node's identity objects over SDO.

    Raises:
        BackendError: The node does not answer or aborts.
    """
    node = network.nodes.get(node_id)
    if not isinstance(node, canopen.RemoteNode):
        node = canopen.RemoteNode(node_id, _PROBE_OD)
        network.add_node(node)
    node.sdo.RESPONSE_TIMEOUT = timeout

    def up(index: int, sub: int = 0) -> int:
        return int.from_bytes(node.sdo.upload(index, sub), "little")

    try:
        return NodeIdentity(
            node_id,
            up(0x1000),
            up(0x1018, 1),
            up(0x1018, 2),
            up(0x1018, 3),
            up(0x1018, 4),
            up(0x2000),
            up(0x2001),
            up(0x2002),
            up(0x2003),
        )
    except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
        raise BackendError(f"node {node_id} did not report its identity: {exc}") from None


def _scan(network: canopen.Network, timeout: float) -> list[int]:
    """Node ids 1..127 that answer a scan, sorted.

    Raises:
        BackendError: None answered.
    """
    network.scanner.reset()
    network.scanner.search()
    time.sleep(max(0.2, timeout))
    found = sorted(network.scanner.nodes)
    if not found:
        raise BackendError("no node answered the scan of node ids 1..127")
    return found


def discover(
    network: canopen.Network, node_ids: Sequence[int], timeout: float = 0.3
) -> tuple[NodeIdentity, ...]:
    """Identities of ``node_ids`` in bus order (empty: scan 1..127 and take who answers)."""
    node_ids = node_ids or _scan(network, timeout)
    return tuple(read_identity(network, n, timeout) for n in node_ids)


def _match(ident: NodeIdentity, library: ModuleLibrary) -> str:
    for name in library:
        m = library[name].identity
        if (m.type_id, m.vendor_id, m.product_code) == (
            ident.type_id,
            ident.vendor_id,
            ident.product_code,
        ):
            return name
    raise BackendError(
        f"node {ident.node_id} reports module type {ident.type_id} (vendor 0x{ident.vendor_id:X}, "
        f"product {ident.product_code}), which no module of the library has"
    )


def modules_from_nodes(
    idents: Iterable[NodeIdentity], library: ModuleLibrary
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Group nodes into modules in bus order: ``((module name, node ids), ...)``."""
    out: list[tuple[str, list[int]]] = []
    next_axis = 0  # axis the next node must serve while a module is incomplete
    last: NodeIdentity | None = None
    for ident in idents:
        served = ident.node_axes if ident.is_drive else 0
        if next_axis:
            assert last is not None
            same = (ident.serial, ident.type_id) == (last.serial, last.type_id)
            if not (same and ident.axis == next_axis):
                raise BackendError(
                    f"node {ident.node_id} should be axis {next_axis + 1} of the module at node "
                    f"{out[-1][1][0]} but reports {ident!r}"
                )
            out[-1][1].append(ident.node_id)
        else:
            if ident.axis != 0:
                raise BackendError(f"node {ident.node_id} starts a module but is {ident!r}")
            out.append((_match(ident, library), [ident.node_id]))
        next_axis = ident.axis + served if ident.axis + served < ident.axes else 0
        last = ident
    if next_axis:
        raise BackendError(f"the bus ends before the last axes of module {out[-1][0]}")
    return tuple((name, tuple(ids)) for name, ids in out)


def check_plan(planned: Assembly, found: Sequence[str]) -> None:
    """Refuse when the discovered module sequence differs from the planned one.

    Raises:
        AssemblyMismatch: Naming both sequences and the first position where they differ.
    """
    plan = list(planned.names)
    got = list(found)
    if plan == got:
        return
    k = next((i for i, (a, b) in enumerate(zip(plan, got, strict=False)) if a != b), None)
    if k is None:
        k = min(len(plan), len(got))
    a = plan[k] if k < len(plan) else "(nothing)"
    b = got[k] if k < len(got) else "(nothing)"
    raise AssemblyMismatch(
        f"discovered assembly differs from the plan; drives not enabled. planned: "
        f"{','.join(plan)}; discovered: {','.join(got)}; first difference at module {k}: "
        f"planned {a}, found {b}"
    )


def discover_drives(
    network: canopen.Network, node_ids: Sequence[int], timeout: float = 0.3
) -> tuple[NodeIdentity, ...]:
    """CiA 301 identities (0x1000, 0x1018) of ``node_ids`` (empty: scan); nothing else is
    read (vendor-specific objects are not assumed to mean anything)."""
    node_ids = node_ids or _scan(network, timeout)
    out = []
    for nid in node_ids:
        node = network.nodes.get(nid)
        if not isinstance(node, canopen.RemoteNode):
            node = canopen.RemoteNode(nid, _PROBE_OD)
            network.add_node(node)
        node.sdo.RESPONSE_TIMEOUT = timeout

        def up(index: int, sub: int = 0, node: canopen.RemoteNode = node) -> int:
            return int.from_bytes(node.sdo.upload(index, sub), "little")

        try:
            dtype, vendor, product = up(0x1000), up(0x1018, 1), up(0x1018, 2)
            revision, serial = up(0x1018, 3), up(0x1018, 4)
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise BackendError(f"node {nid} did not report its identity 0x1018: {exc}") from None
        out.append(NodeIdentity(nid, dtype, vendor, product, revision, serial, 0, 0, 0))
    return tuple(out)


def modules_from_drives(
    idents: Sequence[NodeIdentity], library: ModuleLibrary, declared: Sequence[str]
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Joint modules from the drives' identities, passive modules from ``declared``.

    Returns:
        ``((module name, node ids), ...)`` in assembly order; passive modules have no ids.

    Raises:
        BackendError: A node matches no joint module, a module's drives are incomplete.
        AssemblyMismatch: The drives found are not the declared sequence's joint modules.
    """
    found: list[tuple[str, tuple[int, ...]]] = []
    k = 0
    while k < len(idents):
        ident = idents[k]
        name = _match_drive(ident, library)
        n = len(library[name].active_joints)
        group = idents[k : k + n]
        if len(group) < n or any(
            (g.vendor_id, g.product_code) != (ident.vendor_id, ident.product_code) for g in group
        ):
            raise BackendError(
                f"module {name} at node {ident.node_id} has {n} drives but the next nodes are "
                f"{[g.node_id for g in group]} with other identities"
            )
        found.append((name, tuple(g.node_id for g in group)))
        k += n
    out: list[tuple[str, tuple[int, ...]]] = []
    drives = iter(found)
    for name in declared:
        if not library[name].active_joints:
            out.append((name, ()))
            continue
        got = next(drives, None)
        if got is None or got[0] != name:
            raise AssemblyMismatch(
                f"the drives on the bus ({', '.join(m for m, _ in found)}) are not the joint "
                f"modules of the declared sequence {','.join(declared)}: expected {name}, found "
                f"{got[0] if got else '(nothing)'}; drives not enabled"
            )
        out.append(got)
    rest = [m for m, _ in drives]
    if rest:
        raise AssemblyMismatch(
            f"more drives on the bus than the declared sequence {','.join(declared)} has: "
            f"{rest}; drives not enabled"
        )
    return tuple(out)


def _match_drive(ident: NodeIdentity, library: ModuleLibrary) -> str:
    for name in library:
        m = library[name]
        if m.active_joints and (m.identity.vendor_id, m.identity.product_code) == (
            ident.vendor_id,
            ident.product_code,
        ):
            return name
    raise BackendError(
        f"node {ident.node_id} reports vendor 0x{ident.vendor_id:X}, product "
        f"{ident.product_code} (0x1018), which no joint module of the library has"
    )
