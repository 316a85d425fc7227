"""Which CAN nodes an assembly has, in bus order, and what each one drives.

Every module carries at least one node so that discovery sees the whole module sequence:
a module with drive axes (PowerBall joints, the gripper's two finger slides) has one
CiA 402 drive node per actuated joint; a module without (base, links, the pen with its
passive spring slide) has one identity-only node. Axes of one module share its serial
number, so a scan can tell two adjacent identical modules apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from flexauto.assembly.assembly import Assembly
from flexauto.backends.can.busload import BusLoad
from flexauto.backends.can.config import CanConfig
from flexauto.backends.can.od import DEVICE_TYPE_DRIVE, NodeIdentity
from flexauto.backends.can.pdo import RPDO_POSITION, RPDO_TORQUE, TPDO_STATE
from flexauto.backends.can.units import AxisUnits
from flexauto.errors import BackendError

__all__ = ["AxisLimits", "BusNode", "bus_layout", "layout_busload"]

SERIAL_BASE = 0x00F1_0000
TOOL_DIVIDER = 10  # tool axes (gripper fingers) exchange PDOs every 10th SYNC (50 Hz)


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
        divider: The axis exchanges PDOs every ``divider``-th SYNC (tool axes: 10).
    """

    identity: NodeIdentity
    module_index: int
    module: str
    joint_index: int | None = None
    units: AxisUnits | None = None
    limits: AxisLimits | None = None
    brake: bool = False
    divider: int = 1

    @property
    def node_id(self) -> int:
        """CAN node id."""
        return self.identity.node_id

    @property
    def is_drive(self) -> bool:
        """Whether this node is a drive axis."""
        return self.joint_index is not None

    def __repr__(self) -> str:
        what = f"drives joint {self.joint_index}" if self.is_drive else "identity only"
        return f"BusNode({self.node_id}, module {self.module_index} {self.module!r}, {what})"


def bus_layout(assembly: Assembly, node_ids: Sequence[int] = ()) -> tuple[BusNode, ...]:
    """The nodes of ``assembly`` in bus order (base first).

    Args:
        assembly: The module sequence.
        node_ids: Node ids in bus order; empty: 1, 2, 3, ...

    Raises:
        BackendError: ``node_ids`` has fewer entries than the assembly has nodes.
    """
    joint_index = {info.name: i for i, info in enumerate(assembly.joints)}
    plan: list[tuple[int, int, int]] = []  # (module index, axis, axis count)
    for k, module in enumerate(assembly.modules):
        active = module.active_joints
        plan += [(k, a, len(active)) for a in range(max(1, len(active)))]
    ids = list(node_ids) or list(range(1, len(plan) + 1))
    if len(ids) < len(plan):
        raise BackendError(
            f"assembly {assembly.sequence!r} has {len(plan)} CAN nodes but the config lists "
            f"only {len(ids)} node ids {ids}"
        )
    out = []
    for node_id, (k, axis, count) in zip(ids, plan, strict=False):
        module = assembly.modules[k]
        ident = module.identity
        nid = NodeIdentity(
            node_id=node_id,
            device_type=DEVICE_TYPE_DRIVE if count else 0,
            vendor_id=ident.vendor_id,
            product_code=ident.product_code,
            revision=1,
            serial=SERIAL_BASE + k,
            type_id=ident.type_id,
            axis=axis,
            axes=count,
        )
        if not count:
            out.append(BusNode(nid, k, module.name))
            continue
        joint = module.active_joints[axis]
        limits = AxisLimits(joint.lower, joint.upper, joint.velocity, joint.peak_torque)
        out.append(
            BusNode(
                nid,
                k,
                module.name,
                joint_index[assembly.prefix(k) + joint.name],
                AxisUnits.for_joint(joint, ident, axis),
                limits,
                bool(ident.can.get("brake", False)),
                TOOL_DIVIDER if module.kind == "eef" else 1,
            )
        )
    return tuple(out)


def layout_busload(nodes: Sequence[BusNode], config: CanConfig) -> BusLoad:
    """Worst-case cyclic load of these nodes' PDOs at the configured rate and bitrate."""
    arm = [n for n in nodes if n.is_drive and n.divider == 1]
    tool = [n for n in nodes if n.is_drive and n.divider > 1]
    rpdo = RPDO_TORQUE if config.mode == "torque" else RPDO_POSITION
    return BusLoad.of(
        len(arm),
        [rpdo.size],
        [TPDO_STATE.size],
        config.rate,
        config.bitrate,
        len(tool),
        tool[0].divider if tool else 1,
    )
