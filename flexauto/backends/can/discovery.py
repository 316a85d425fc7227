"""Module discovery: read every node's identity over SDO and rebuild the assembly.

Runs before any drive is enabled (no SDO traffic during cyclic operation). Each node
reports 0x1000 device type, 0x1018 identity, 0x2000 module type ID, 0x2001 axis index,
0x2002 axis count and 0x2003 axes on the node; the drive axes of one module are consecutive
nodes with the module's serial number (a tool node serves all of its module's axes), every
other module has one identity-only node. Modules are matched to the library
by type ID, vendor ID and product code.

With drive profiles (``[drives]`` of the config, real devices) only CiA 301 objects are read:
0x1000 and 0x1018 (vendor, product, revision, serial) - the vendor's 0x2000.. objects mean
something else on a PowerBall. Drives of one kind report one identity whatever module they
sit in, and a vendor's module database has none, so the declared sequence (``[assembly]``,
or the robot being run) places the modules: the drive nodes in bus order are its joint
modules' axes, and each must report the identity expected for its module
(:mod:`~flexauto.backends.can.drive_identity`); the modules without a node (base, links,
tools without electronics) come from the declared sequence.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING

import canopen

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can.od import DEVICE_TYPE_DRIVE, NodeIdentity, build_od
from flexauto.errors import BackendError
from flexauto.modules.library import ModuleLibrary

if TYPE_CHECKING:
    from flexauto.backends.can.drive_identity import DriveIdentity
    from flexauto.modules.data import ModuleData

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


@contextlib.contextmanager
def _abort_unlogged() -> Iterator[None]:
    """canopen logs the abort it sends a node that does not answer ("Transfer aborted by
    client ...", to stderr where logging is not set up) before it raises: the error we raise
    from it names the node, so that line is dropped while identities are read."""
    logger = logging.getLogger("canopen.sdo.client")

    def keep(record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Transfer aborted by client")

    logger.addFilter(keep)
    try:
        yield
    finally:
        logger.removeFilter(keep)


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
        with _abort_unlogged():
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


def _match(ident: NodeIdentity, library: ModuleLibrary | Mapping[str, ModuleData]) -> str:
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
    idents: Iterable[NodeIdentity], library: ModuleLibrary | Mapping[str, ModuleData]
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Group nodes into modules in bus order: ``((module name, node ids), ...)``; each
    module is the first of ``library`` (in its order) with the node's type, vendor and
    product."""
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
            with _abort_unlogged():
                dtype, vendor, product = up(0x1000), up(0x1018, 1), up(0x1018, 2)
                revision, serial = up(0x1018, 3), up(0x1018, 4)
        except (canopen.SdoCommunicationError, canopen.SdoAbortedError) as exc:
            raise BackendError(f"node {nid} did not report its identity 0x1018: {exc}") from None
        out.append(NodeIdentity(nid, dtype, vendor, product, revision, serial, 0, 0, 0))
    return tuple(out)


def modules_from_drives(
    idents: Sequence[NodeIdentity],
    declared: Sequence[ModuleData],
    expected: Mapping[str, DriveIdentity],
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """The declared modules placed on the drives found: the drive nodes in bus order are the
    joint modules' axes in ``declared`` order, each checked against ``expected`` (see
    :mod:`~flexauto.backends.can.drive_identity`); modules without drives get no node.

    Returns:
        ``((module name, node ids), ...)`` in assembly order; passive modules have no ids.

    Raises:
        AssemblyMismatch: A node reports another identity than its module's drives, or the
            bus has fewer or more drives than the declared joint modules; drives not enabled.
    """
    sequence = ",".join(m.name for m in declared)
    need = sum(len(m.active_joints) for m in declared)
    found = ", ".join(str(i.node_id) for i in idents)
    out: list[tuple[str, tuple[int, ...]]] = []
    k = 0
    for pos, m in enumerate(declared):
        n = len(m.active_joints)
        group = tuple(idents[k : k + n])
        if len(group) < n:
            raise AssemblyMismatch(
                f"the bus has {len(idents)} drive nodes ({found or 'none'}), the declared "
                f"sequence {sequence} {need} (module {m.label} at position {pos} has no node "
                f"for axis {len(group) + 1} of {n}); drives not enabled"
            )
        exp = expected.get(m.name)
        for axis, ident in enumerate(group):
            if exp is not None and not exp.matches(ident):
                raise AssemblyMismatch(_wrong_drive(ident, m, pos, axis, sequence, exp, expected))
        out.append((m.name, tuple(i.node_id for i in group)))
        k += n
    if k < len(idents):
        rest = ", ".join(str(i.node_id) for i in idents[k:])
        raise AssemblyMismatch(
            f"the bus has {len(idents)} drive nodes, the declared sequence {sequence} {need}: "
            f"nodes {rest} belong to no module of it; drives not enabled"
        )
    return tuple(out)


def _wrong_drive(
    ident: NodeIdentity,
    module: ModuleData,
    pos: int,
    axis: int,
    sequence: str,
    exp: DriveIdentity,
    expected: Mapping[str, DriveIdentity],
) -> str:
    """The message of a drive node whose identity is not its module's."""
    others = [
        e.module
        for name, e in expected.items()
        if name != module.name and e.known and e.matches(ident)
    ]
    hint = f"; that is what the drives of {' and '.join(others)} report" if others else ""
    return (
        f"node {ident.node_id} reports vendor 0x{ident.vendor_id:X}, product "
        f"0x{ident.product_code:X} (0x1018), but the declared sequence {sequence} puts axis "
        f"{axis + 1} of module {module.label} (position {pos}) there, whose drives report "
        f"{exp.text()} (from {exp.source}; {exp.line}){hint}; drives not enabled"
    )
