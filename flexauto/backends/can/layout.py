"""Which CAN nodes an assembly has, in bus order, and what each one drives.

The cyclic mode the drives run in (``CYCLIC_MODES``, ``best_mode``, ``chosen_mode``) is
chosen in :mod:`flexauto.backends.can.cyclic_mode` and re-exported here.

Every module carries at least one node so that discovery sees the whole module sequence:
a joint module (PowerBall) has one CiA 402 drive node per actuated joint; an end-effector
with several actuated joints (the gripper's two finger slides) has one *tool node* serving
all of them, so the fingers run at the full rate for the bus time of one arm axis; a module
without actuated joints (base, links, the pen with its passive spring slide) has one
identity-only node. Nodes of one module share its serial number, so a scan can tell two
adjacent identical modules apart. A :class:`BusNode` is one axis (or one identity-only
node); the axes of a tool node share its node id and differ by ``slot``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can.busload import BusLoad
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.cyclic_mode import CYCLIC_MODES, best_mode, chosen_mode
from flexauto.backends.can.drive_identity import DriveIdentity, profile_for
from flexauto.backends.can.od import DEVICE_TYPE_DRIVE, NodeIdentity
from flexauto.backends.can.pdo import (
    RPDO_CSP,
    RPDO_IP,
    RPDO_POSITION,
    RPDO_TORQUE,
    TOOL_RPDO,
    TOOL_TPDO,
    TPDO_COMPACT,
    TPDO_STATE,
    PdoLayout,
)
from flexauto.backends.can.profile import DriveProfile
from flexauto.backends.can.units import AxisUnits
from flexauto.errors import BackendError

__all__ = [
    "CYCLIC_MODES",
    "AxisLimits",
    "BusNode",
    "best_mode",
    "bus_layout",
    "chosen_mode",
    "layout_busload",
    "node_pdos",
]

SERIAL_BASE = 0x00F1_0000


@dataclass(frozen=True)
class AxisLimits:
    """Limits a command is clamped to before it leaves.

    Attributes:
        lower: Lower position limit [rad] or [m].
        upper: Upper position limit [rad] or [m].
        velocity: Velocity limit [rad/s] or [m/s].
        torque: Torque limit [N m] or force limit [N].
    """

    lower: float
    upper: float
    velocity: float
    torque: float


@dataclass(frozen=True)
class BusNode:
    """One node of the bus.

    Attributes:
        identity: What the node reports (node id, identity, module type, axis).
        module_index: Position of its module in the assembly.
        module: Module name.
        joint_index: Index of the driven joint in ``Assembly.joints`` (None: identity only).
        units: Unit factors of the drive axis (None: identity only).
        limits: Limits from the module data (None: identity only).
        brake: Whether the axis has a holding brake (module data ``can.brake``); drives
            without one hold with torque in a safe stop.
        slot: Index of the axis on its node (tool node: 0, 1, ...; else 0).
        profile: The drive's EDS/DCF profile (None: the dictionary built in code).
    """

    identity: NodeIdentity
    module_index: int
    module: str
    joint_index: int | None = None
    units: AxisUnits | None = None
    limits: AxisLimits | None = None
    brake: bool = False
    slot: int = 0
    profile: DriveProfile | None = None

    @property
    def node_id(self) -> int:
        """CAN node id."""
        return self.identity.node_id

    @property
    def is_drive(self) -> bool:
        """Whether this node is a drive axis."""
        return self.joint_index is not None

    @property
    def is_tool(self) -> bool:
        """Whether the axis is served by a tool node (with other axes)."""
        return self.identity.node_axes > 1

    def __repr__(self) -> str:
        what = f"drives joint {self.joint_index}" if self.is_drive else "identity only"
        return f"BusNode({self.node_id}, module {self.module_index} {self.module!r}, {what})"


def bus_layout(
    assembly: Assembly,
    node_ids: Sequence[int] = (),
    profiles: Mapping[str, DriveProfile] | None = None,
    source: str = "",
    identities: Mapping[str, DriveIdentity] | None = None,
) -> tuple[BusNode, ...]:
    """The nodes of ``assembly`` in bus order (base first).

    Args:
        assembly: The module sequence.
        node_ids: Node ids in bus order; empty: 1, 2, 3, ...
        source: The configuration file the node ids came from (for messages).
        profiles: Module name -> drive profile (``[drives]``): then each actuated joint of
            those modules is one node as its device file describes it, and modules without
            actuated joints have no node (as on a real LWA-4P).
        identities: Module name -> the identity its drives report (with ``profiles``;
            :func:`~flexauto.backends.can.drive_identity.drive_identities`); default and
            other modules: the module data's.

    Raises:
        BackendError: ``node_ids`` has fewer entries than the assembly has nodes, or a
            module with drives has no profile.
    """
    joint_index = {info.name: i for i, info in enumerate(assembly.joints)}
    plan = _node_plan(assembly, profiles, source)
    ids = list(node_ids) or list(range(1, len(plan) + 1))
    if len(ids) < len(plan):
        raise BackendError(
            f"{source or 'CAN config'}: node_ids lists {len(ids)} ids {ids}, but assembly "
            f"{assembly.sequence!r} has {len(plan)} CAN nodes; accepted: at least {len(plan)} "
            "distinct ids (or none: 1, 2, 3, ...)"
        )
    out: list[BusNode] = []
    for node_id, planned in zip(ids, plan, strict=False):
        k = planned[0]
        module = assembly.modules[k]
        profile = profile_for(module, profiles) if profiles is not None else None
        expected = (identities or {}).get(module.name) if profile is not None else None
        out += _node_axes(assembly, node_id, planned, profile, joint_index, expected)
    return tuple(out)


_Planned = tuple[int, int, int, int]  # (module, first axis, axis count, node axes)


def _node_plan(
    assembly: Assembly, profiles: Mapping[str, DriveProfile] | None, source: str = ""
) -> list[_Planned]:
    """One entry per CAN node in bus order: ``(module, first axis, axis count, node axes)``
    (see :func:`bus_layout` for what a module carries, with and without profiles);
    ``source``: the config file, for messages."""
    plan: list[_Planned] = []
    for k, module in enumerate(assembly.modules):
        n = len(module.active_joints)
        if profiles is not None:
            if n and profile_for(module, profiles) is None:
                raise BackendError(
                    f"{source or 'CAN config'}: module {module.label} (position {k} of "
                    f"{assembly.sequence!r}) has drives but no drive profile; add "
                    f'{module.name} = "<profile TOML>" to [drives] (given for '
                    f"{', '.join(sorted(profiles))})"
                )
            plan += [(k, a, n, 1) for a in range(n)]
        elif n > 1 and module.kind == "eef":
            plan.append((k, 0, n, n))
        else:
            plan += [(k, a, n, min(n, 1)) for a in range(max(1, n))]
    return plan


def _node_axes(
    assembly: Assembly,
    node_id: int,
    planned: _Planned,
    profile: DriveProfile | None,
    joint_index: Mapping[str, int],
    expected: DriveIdentity | None = None,
) -> list[BusNode]:
    """The BusNodes of one planned node: one per axis it serves, one if identity-only;
    ``expected``: the identity its drives report (default: the module data's)."""
    k, axis, count, served = planned
    module = assembly.modules[k]
    ident = module.identity
    vendor, product = (
        expected.reported() if expected is not None else (ident.vendor_id, ident.product_code)
    )
    nid = NodeIdentity(
        node_id=node_id,
        device_type=DEVICE_TYPE_DRIVE if count else 0,
        vendor_id=vendor,
        product_code=product,
        revision=1,
        serial=SERIAL_BASE + (k if profile is None else 0x100 * k + axis),
        type_id=ident.type_id,
        axis=axis,
        axes=count,
        node_axes=served,
    )
    if not count:
        return [BusNode(nid, k, module.name)]
    out = []
    for slot in range(served):
        joint = module.active_joints[axis + slot]
        limits = AxisLimits(joint.lower, joint.upper, joint.velocity, joint.peak_torque)
        try:
            units = AxisUnits.for_joint(joint, ident, axis + slot)
        except BackendError as exc:  # name the module
            raise BackendError(f"module {k} {module.name!r}, {exc}") from None
        if profile is not None:
            _check_gear(profile, module.label, joint.name, joint.gear_ratio)
            units = AxisUnits(
                units.kind, profile.position_unit, profile.velocity_unit, units.rated_torque
            )
        out.append(
            BusNode(
                nid,
                k,
                module.name,
                joint_index[assembly.prefix(k) + joint.name],
                units,
                limits,
                bool(ident.can.get("brake", False)),
                slot,
                profile,
            )
        )
    return out


def _check_gear(profile: DriveProfile, module: str, joint: str, gear_ratio: float) -> None:
    """A profile whose units are drive side (``gear`` other than 1) must have the joint's
    gear (module data), else every position it converts is off by their ratio.

    Raises:
        BackendError: Naming the module, the joint, both gears and the profile.
    """
    if profile.gear == 1.0 or gear_ratio in (0.0, 1.0) or abs(profile.gear - gear_ratio) < 1e-9:
        return
    raise BackendError(
        f"drive profile {profile.source}: gear {profile.gear:g}, but joint {joint} of module "
        f"{module} has gear {gear_ratio:g} (module data): its drive-side units would put the "
        f"joint {profile.gear / gear_ratio:g} x off; give that module a profile with gear = "
        f"{gear_ratio:g} in [drives]"
    )


def node_pdos(
    node: BusNode, config: CanConfig, mode: int | None = None
) -> tuple[PdoLayout, PdoLayout]:
    """``(receive PDO, transmit PDO)`` of a drive or tool node in ``mode`` (default: the
    config's mode; ``auto`` there means the best mode of the node's profile).

    A profile drive maps only what its dictionary has: torque actual 0x6077 only where
    present (and ``torque_actual`` is set); position modes carry no torque offset.
    """
    if node.is_tool:
        return TOOL_RPDO, TOOL_TPDO
    if mode is None:
        mode = config.mode_number or best_mode([node])
    p = node.profile
    if p is None:
        rpdo = RPDO_TORQUE if mode == 10 else RPDO_POSITION
        return rpdo, TPDO_STATE if config.torque_actual else TPDO_COMPACT
    rpdo = {7: RPDO_IP, 8: RPDO_CSP, 10: RPDO_TORQUE}[mode]
    obj = p.od.get(0x6077)
    full = config.torque_actual and bool(getattr(obj, "pdo_mappable", False))
    return rpdo, TPDO_STATE if full else TPDO_COMPACT


def layout_busload(nodes: Sequence[BusNode], config: CanConfig, mode: int | None = None) -> BusLoad:
    """Worst-case cyclic load of these nodes' PDOs at the configured rate and bitrate."""
    axes = [n for n in nodes if n.is_drive and not n.is_tool]
    tools = {n.node_id: n for n in nodes if n.is_tool}
    if mode is None and axes:
        mode = config.mode_number or best_mode(axes)
    rpdo, tpdo = node_pdos(axes[0], config, mode) if axes else (RPDO_TORQUE, TPDO_STATE)
    extra = [size for t in tools.values() for size in (p.size for p in node_pdos(t, config))]
    return BusLoad.of(len(axes), [rpdo.size], [tpdo.size], config.rate, config.bitrate, extra)
