"""Which objects the master needs from a drive, per mode, and which it can do without.

A required object missing from a drive's dictionary stops set-up before anything is
enabled, naming node, object and device file. An optional one is skipped and said once
(``DrivePlan.skipped``): the master then uses the module data (rated torque, limits) or
does without (a drive without 0x6007 reacts to a lost master as its profile says).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from canopen import objectdictionary as odm

from flexauto.backends.can.profile import MODE_NAMES, has_object
from flexauto.errors import BackendError

__all__ = ["OPTIONAL", "REQUIRED", "DrivePlan", "check_objects", "skipped_lines"]

Key = tuple[int, int]

REQUIRED: dict[int | None, tuple[tuple[Key, str], ...]] = {
    None: (
        ((0x1000, 0), "device type"),
        ((0x1018, 1), "identity: vendor ID"),
        ((0x1018, 2), "identity: product code"),
        ((0x6040, 0), "controlword"),
        ((0x6041, 0), "statusword"),
        ((0x6060, 0), "modes of operation"),
        ((0x6064, 0), "position actual value"),
        ((0x1400, 1), "RPDO 1 communication"),
        ((0x1600, 0), "RPDO 1 mapping"),
        ((0x1800, 1), "TPDO 1 communication"),
        ((0x1A00, 0), "TPDO 1 mapping"),
    ),
    7: (((0x60C1, 1), "interpolation data record (setpoint)"),),
    8: (((0x607A, 0), "target position"),),
    10: (((0x6071, 0), "target torque"),),
}
OPTIONAL: tuple[tuple[Key, str, str], ...] = (
    ((0x6502, 0), "supported drive modes", "modes from the profile"),
    ((0x6061, 0), "modes of operation display", "mode not read back"),
    ((0x6076, 0), "rated torque", "rated torque from the module data"),
    ((0x6072, 0), "max torque", "torque limit from the module data"),
    ((0x607D, 1), "software position limit", "position limits from the module data"),
    ((0x607F, 0), "max profile velocity", "velocity limit from the module data"),
    ((0x1017, 0), "producer heartbeat time", "no heartbeat from this drive"),
    ((0x1016, 1), "consumer heartbeat time", "the drive cannot watch the master's heartbeat"),
    ((0x6007, 0), "abort connection option code", "the device's own reaction to a lost master"),
)
_MODE_OPTIONAL = {7: (((0x60C2, 1), "interpolation time period", "period not written"),)}


@dataclass(frozen=True)
class DrivePlan:
    """What the master will use on one drive.

    Attributes:
        node_id: Node id.
        file: Device file name (for messages).
        mode: Mode of operation.
        skipped: One line per optional object the drive lacks.
    """

    node_id: int
    file: str
    mode: int
    skipped: tuple[str, ...]

    def has_skipped(self, index: int) -> bool:
        """Whether optional object ``index`` is missing."""
        return any(line.startswith(f"0x{index:04X}") for line in self.skipped)

    def __repr__(self) -> str:
        return (
            f"DrivePlan(node {self.node_id}, {self.file}, mode {self.mode}, "
            f"{len(self.skipped)} skipped)"
        )


def check_objects(od: odm.ObjectDictionary, node_id: int, file: str, mode: int) -> DrivePlan:
    """Check a drive's dictionary for ``mode``.

    Raises:
        BackendError: A required object is missing: names node, object, mode and file.
    """
    for key, what in (*REQUIRED[None], *REQUIRED.get(mode, ())):
        if not has_object(od, *key):
            sub = f":{key[1]}" if key[1] else ""
            raise BackendError(
                f"node {node_id}: required object 0x{key[0]:04X}{sub} ({what}) for mode "
                f"{mode} ({MODE_NAMES.get(mode, '?')}) is missing from its dictionary {file}; "
                "no drive was enabled"
            )
    skipped = [
        f"0x{key[0]:04X} {what} missing: {then}"
        for key, what, then in (*OPTIONAL, *_MODE_OPTIONAL.get(mode, ()))
        if not has_object(od, *key)
    ]
    return DrivePlan(node_id, file, mode, tuple(skipped))


def skipped_lines(plans: Sequence[DrivePlan]) -> list[str]:
    """Each missing optional object once, with the nodes that lack it."""
    nodes: dict[str, list[int]] = {}
    for plan in plans:
        for line in plan.skipped:
            nodes.setdefault(f"{line} ({plan.file})", []).append(plan.node_id)
    return [f"nodes {ids}: {line}" for line, ids in nodes.items()]
