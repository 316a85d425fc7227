"""A twin node's object dictionary, as the commissioned device reports it.

Built in code (:func:`~flexauto.backends.can.od.build_od`) from the node's identity, units and
limits, or its drive profile's EDS/DCF for its node id (:func:`node_od`); then what the
commissioned device reports beyond its file: identity (0x1018), rated torque (0x6076), torque,
position and velocity limits, supported modes (0x6502), zero where the file is blank
(:func:`commission`).
"""

from __future__ import annotations

import canopen
from canopen import objectdictionary as odm

from flexauto.backends.can.layout import BusNode
from flexauto.backends.can.od import build_od
from flexauto.backends.can.profile import has_object

__all__ = ["commission", "max_velocity_ticks", "node_od"]


def node_od(node: BusNode) -> odm.ObjectDictionary:
    """The node's dictionary: built in code, or its profile's EDS/DCF for its node id."""
    if node.profile is not None:
        return node.profile.od_for(node.node_id)
    return build_od(
        node.identity,
        rated_torque_od=node.units.rated_torque_od if node.units else 1000,
        max_torque=_max_torque_permille(node),
        limits_ticks=_limit_ticks(node),
        max_velocity_ticks=max_velocity_ticks(node),
    )


def max_velocity_ticks(node: BusNode) -> int:
    if node.units is None or node.limits is None:
        return 0
    return node.units.velocity_to_ticks(node.limits.velocity)


def _max_torque_permille(node: BusNode) -> int:
    if node.units is None or node.limits is None:
        return 1000
    return min(65535, abs(node.units.torque_to_permille(node.limits.torque)))


def _limit_ticks(node: BusNode) -> tuple[int, int]:
    if node.units is None or node.limits is None:
        return (0, 0)
    return (
        node.units.position_to_ticks(node.limits.lower),
        node.units.position_to_ticks(node.limits.upper),
    )


def commission(local: canopen.LocalNode, node: BusNode, max_velocity: int) -> None:
    """What a commissioned device reports beyond its file: identity, rated torque, limits,
    supported modes (only objects the dictionary has)."""
    od = local.object_dictionary
    ident = node.identity
    values: list[tuple[int, int, int]] = [
        (0x1018, 1, ident.vendor_id),
        (0x1018, 2, ident.product_code),
        (0x1018, 3, ident.revision),
        (0x1018, 4, ident.serial),
    ]
    if _empty(od, 0x1000):
        values.append((0x1000, 0, ident.device_type))
    if node.units is not None:
        gear = node.profile.gear if node.profile is not None else 1.0
        values.append((0x6076, 0, round(node.units.rated_torque_od / gear)))
        values.append((0x6072, 0, _max_torque_permille(node)))
        lo, hi = _limit_ticks(node)
        values += [(0x607D, 1, lo), (0x607D, 2, hi), (0x607F, 0, max_velocity)]
    if node.profile is not None and _empty(od, 0x6502):
        values.append((0x6502, 0, node.profile.supported_bits))
    for obj in od.values():  # a device answers every object: zero where the file is blank
        for var in [obj] if isinstance(obj, odm.ODVariable) else list(obj.subindices.values()):
            if var.value is None and var.default is None and var.data_type in odm.INTEGER_TYPES:
                zero = min(max(0, var.min or 0), 0 if var.max is None else var.max)
                local.data_store.setdefault(var.index, {})[var.subindex] = var.encode_raw(zero)
    for index, sub, value in values:
        if has_object(od, index, sub):
            obj = od[index]
            var = obj if isinstance(obj, odm.ODVariable) else obj[sub]
            local.data_store.setdefault(index, {})[sub] = var.encode_raw(value)


def _empty(od: odm.ObjectDictionary, index: int) -> bool:
    obj = od.get(index)
    return isinstance(obj, odm.ODVariable) and obj.value is None and obj.default is None
