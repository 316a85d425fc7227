"""The object dictionary of one CAN node, built in code (no EDS file).

Three kinds of node: a CiA 402 drive axis (device type 0x00020192), the tool node of a
gripper (the same profile, one state machine for all fingers, finger forces and positions
in 0x2100 / 0x2110, see :mod:`~flexauto.backends.can.pdo`) and an identity-only node
(device type 0) that a passive module (base, link, pen) carries so that discovery sees every
module in bus order. All hold the CiA 301 identity 0x1018 and the manufacturer objects
0x2000 (module type ID of our module data), 0x2001 (axis index in the module), 0x2002
(number of drive axes in the module) and 0x2003 (axes on this node). A drive adds the
CiA 402 objects and four PDOs each way (communication 0x1400+ / 0x1800+, mapping 0x1600+ /
0x1A00+).
"""

from __future__ import annotations

from dataclasses import dataclass

from canopen import objectdictionary as odm
from canopen.objectdictionary import ODArray, ODRecord, ODVariable, datatypes

__all__ = [
    "DEVICE_TYPE_DRIVE",
    "N_PDO",
    "NodeIdentity",
    "build_od",
]

DEVICE_TYPE_DRIVE = 0x00020192  # CiA 402, servo drive
N_PDO = 4


@dataclass(frozen=True)
class NodeIdentity:
    """What a node tells about itself (0x1000, 0x1018, 0x2000..0x2002).

    Attributes:
        node_id: CAN node id.
        device_type: 0x1000 (``DEVICE_TYPE_DRIVE`` or 0 for identity-only).
        vendor_id: 0x1018:1.
        product_code: 0x1018:2.
        revision: 0x1018:3.
        serial: 0x1018:4.
        type_id: 0x2000, the module type ID of the module data.
        axis: 0x2001, index of this axis in its module (0 for identity-only nodes).
        axes: 0x2002, number of drive axes in the module (0 for passive modules).
        node_axes: 0x2003, axes this node serves from ``axis`` on: 1 for a drive axis, all
            of the tool's for the tool node (the gripper's fingers), 0 for identity-only.
    """

    node_id: int
    device_type: int
    vendor_id: int
    product_code: int
    revision: int
    serial: int
    type_id: int
    axis: int
    axes: int
    node_axes: int = 1

    @property
    def is_drive(self) -> bool:
        """Whether the node is a CiA 402 drive."""
        return self.device_type & 0xFFFF == 0x0192

    def __repr__(self) -> str:
        if not self.is_drive:
            what = "identity only"
        elif self.node_axes > 1:
            what = f"tool node, axes {self.axis + 1}..{self.axis + self.node_axes}/{self.axes}"
        else:
            what = f"axis {self.axis + 1}/{self.axes}"
        return (
            f"NodeIdentity(node {self.node_id}, type {self.type_id}, vendor 0x{self.vendor_id:X}, "
            f"product {self.product_code}, serial {self.serial}, {what})"
        )


def _var(
    name: str, index: int, sub: int, dtype: int, access: str = "rw", default: int = 0
) -> ODVariable:
    v = ODVariable(name, index, sub)
    v.data_type = dtype
    v.access_type = access
    v.default = default
    return v


def _add(od: odm.ObjectDictionary, *variables: ODVariable) -> None:
    for v in variables:
        od.add_object(v)


def _record(od: odm.ObjectDictionary, name: str, index: int, subs: list[ODVariable]) -> None:
    rec = ODRecord(name, index)
    count = _var(f"{name} count", index, 0, datatypes.UNSIGNED8, "ro", len(subs))
    rec.add_member(count)
    for v in subs:
        rec.add_member(v)
    od.add_object(rec)


def _pdo_objects(od: odm.ObjectDictionary, node_id: int) -> None:
    u8, u16, u32 = datatypes.UNSIGNED8, datatypes.UNSIGNED16, datatypes.UNSIGNED32
    for k in range(N_PDO):
        for com, mapping, base, what in (
            (0x1400, 0x1600, 0x200, "RPDO"),
            (0x1800, 0x1A00, 0x180, "TPDO"),
        ):
            cob = (base + 0x100 * k + node_id) | (0 if k == 0 else 0x8000_0000)
            _record(
                od,
                f"{what}{k + 1} communication",
                com + k,
                [
                    _var("COB-ID", com + k, 1, u32, "rw", cob),
                    _var("transmission type", com + k, 2, u8, "rw", 1),
                    _var("inhibit time", com + k, 3, u16, "rw", 0),
                    _var("reserved", com + k, 4, u8, "rw", 0),
                    _var("event timer", com + k, 5, u16, "rw", 0),
                ],
            )
            arr = ODArray(f"{what}{k + 1} mapping", mapping + k)
            n = _var("number of mapped objects", mapping + k, 0, u8, "rw", 0)
            arr.add_member(n)
            for sub in range(1, 9):
                arr.add_member(_var(f"mapped object {sub}", mapping + k, sub, u32, "rw", 0))
            od.add_object(arr)


def build_od(
    ident: NodeIdentity,
    *,
    rated_torque_od: int = 1000,
    max_torque: int = 1000,
    limits_ticks: tuple[int, int] = (0, 0),
    max_velocity_ticks: int = 0,
    heartbeat_ms: int = 0,
) -> odm.ObjectDictionary:
    """The object dictionary of one node, defaults set from its identity and drive data.

    Args:
        ident: Identity values (defaults of 0x1000, 0x1018, 0x2000..0x2002).
        rated_torque_od: 0x6076, rated torque [mN m] (drives).
        max_torque: 0x6072, torque limit [per mille of rated] (drives).
        limits_ticks: 0x607D:1/2, software position limits [position ticks] (drives).
        max_velocity_ticks: 0x607F, velocity limit [velocity ticks] (drives).
        heartbeat_ms: 0x1017 default [ms].
    """
    od = odm.ObjectDictionary()
    od.node_id = ident.node_id
    _identity_objects(od, ident, heartbeat_ms)
    if not ident.is_drive:
        return od
    _drive_objects(od, rated_torque_od, max_torque, limits_ticks, max_velocity_ticks)
    if ident.node_axes > 1:
        _tool_node_objects(od, ident.node_axes)
    _pdo_objects(od, ident.node_id)
    _mark_mappable(od)
    return od


def _identity_objects(od: odm.ObjectDictionary, ident: NodeIdentity, heartbeat_ms: int) -> None:
    """What every node holds: CiA 301 communication objects, the identity 0x1018 and the
    manufacturer objects 0x2000..0x2003."""
    u8, u16, u32 = datatypes.UNSIGNED8, datatypes.UNSIGNED16, datatypes.UNSIGNED32
    _add(
        od,
        _var("device type", 0x1000, 0, u32, "ro", ident.device_type),
        _var("error register", 0x1001, 0, u8, "ro", 0),
        _var("COB-ID SYNC", 0x1005, 0, u32, "rw", 0x80),
        _var("communication cycle period", 0x1006, 0, u32, "rw", 0),
        _var("producer heartbeat time", 0x1017, 0, u16, "rw", heartbeat_ms),
        _var("module type ID", 0x2000, 0, u32, "ro", ident.type_id),
        _var("axis index", 0x2001, 0, u8, "ro", ident.axis),
        _var("axis count", 0x2002, 0, u8, "ro", ident.axes),
        _var("axes on this node", 0x2003, 0, u8, "ro", ident.node_axes),
    )
    _record(
        od,
        "identity",
        0x1018,
        [
            _var("vendor-ID", 0x1018, 1, u32, "ro", ident.vendor_id),
            _var("product code", 0x1018, 2, u32, "ro", ident.product_code),
            _var("revision number", 0x1018, 3, u32, "ro", ident.revision),
            _var("serial number", 0x1018, 4, u32, "ro", ident.serial),
        ],
    )


def _drive_objects(
    od: odm.ObjectDictionary,
    rated_torque_od: int,
    max_torque: int,
    limits_ticks: tuple[int, int],
    max_velocity_ticks: int,
) -> None:
    """The CiA 402 objects of a drive, its heartbeat consumer 0x1016 and position limits
    0x607D (arguments as in :func:`build_od`)."""
    i8, i16, i32 = datatypes.INTEGER8, datatypes.INTEGER16, datatypes.INTEGER32
    u8, u16, u32 = datatypes.UNSIGNED8, datatypes.UNSIGNED16, datatypes.UNSIGNED32
    _add(
        od,
        _var("controlword", 0x6040, 0, u16, "rw", 0),
        _var("statusword", 0x6041, 0, u16, "ro", 0),
        _var("modes of operation", 0x6060, 0, i8, "rw", 0),
        _var("modes of operation display", 0x6061, 0, i8, "ro", 0),
        _var("position actual value", 0x6064, 0, i32, "ro", 0),
        _var("velocity actual value", 0x606C, 0, i32, "ro", 0),
        _var("target torque", 0x6071, 0, i16, "rw", 0),
        _var("max torque", 0x6072, 0, u16, "rw", max_torque),
        _var("rated torque", 0x6076, 0, u32, "ro", rated_torque_od),
        _var("torque actual value", 0x6077, 0, i16, "ro", 0),
        _var("target position", 0x607A, 0, i32, "rw", 0),
        _var("max profile velocity", 0x607F, 0, u32, "rw", max_velocity_ticks),
        _var("torque offset", 0x60B2, 0, i16, "rw", 0),
        _var("abort connection option code", 0x6007, 0, i16, "rw", 1),
        _var("supported drive modes", 0x6502, 0, u32, "ro", 1 << 7 | 1 << 9),
    )
    arr = ODArray("consumer heartbeat time", 0x1016)
    arr.add_member(_var("number of entries", 0x1016, 0, u8, "ro", 1))
    arr.add_member(_var("consumer heartbeat time 1", 0x1016, 1, u32, "rw", 0))
    od.add_object(arr)
    _record(
        od,
        "software position limit",
        0x607D,
        [
            _var("min position limit", 0x607D, 1, i32, "rw", limits_ticks[0]),
            _var("max position limit", 0x607D, 2, i32, "rw", limits_ticks[1]),
        ],
    )


def _tool_node_objects(od: odm.ObjectDictionary, node_axes: int) -> None:
    """The tool node's per-finger arrays: force targets 0x2100, positions 0x2110."""
    for index, name, access in (
        (0x2100, "finger force target", "rw"),
        (0x2110, "finger position", "ro"),
    ):
        arr = ODArray(f"{name}s", index)
        arr.add_member(_var(f"{name} count", index, 0, datatypes.UNSIGNED8, "ro", node_axes))
        for sub in range(1, node_axes + 1):
            arr.add_member(_var(f"{name} {sub}", index, sub, datatypes.INTEGER16, access, 0))
        od.add_object(arr)


def _mark_mappable(od: odm.ObjectDictionary) -> None:
    """Mark the objects of ``_MAPPABLE`` PDO-mappable (an array's entries, not its count)."""
    for index in _MAPPABLE:
        if index in od:
            obj = od[index]
            for v in obj.subindices.values() if hasattr(obj, "subindices") else [obj]:
                v.pdo_mappable = v.subindex != 0 or not hasattr(obj, "subindices")


_MAPPABLE = (0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x606C, 0x6071, 0x6077, 0x607A, 0x60B2,
             0x2100, 0x2110)  # fmt: skip
