"""The cyclic mode of operation the drives of a bus run in.

Torque (CST, 10: the generated controller's torques), cyclic synchronous position (CSP, 8) or
interpolated position (IP, 7): the one a config or ``--mode`` asks for where every drive
supports it (:func:`chosen_mode`), else the best they all support (:func:`best_mode`), from
what each drive reports in 0x6502 or, before any bus traffic, its profile's modes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from flexauto.backends.can.profile import MODE_NAMES
from flexauto.errors import BackendError

if TYPE_CHECKING:
    from flexauto.backends.can.layout import BusNode

__all__ = ["CYCLIC_MODES", "best_mode", "chosen_mode"]

CYCLIC_MODES = (10, 8, 7)  # best first: torque (the generated controller), CSP, IP


def best_mode(
    nodes: Sequence[BusNode], supported: Mapping[int, Sequence[int]] | None = None
) -> int:
    """The best cyclic mode every drive supports (cst > csp > ip).

    Args:
        nodes: Drive axes.
        supported: Node id -> modes it reports (0x6502); default: the profiles' (built-in
            dictionaries support 8 and 10).

    Raises:
        BackendError: No cyclic mode is common to all drives; names each drive's modes.
    """
    modes = _drive_modes(nodes, supported)
    for m in CYCLIC_MODES:
        if all(m in ms for ms in modes.values()):
            return m
    raise BackendError(
        "no cyclic mode (ip 7, csp 8, cst 10) is supported by every drive: "
        + ", ".join(f"node {nid}: {list(ms)}" for nid, ms in modes.items())
    )


def _drive_modes(
    nodes: Sequence[BusNode], supported: Mapping[int, Sequence[int]] | None
) -> dict[int, tuple[int, ...]]:
    """Node id -> the modes each drive supports (``supported``, else its profile's)."""
    modes = {}
    for n in nodes:
        if not n.is_drive:
            continue
        if supported is not None and n.node_id in supported:
            modes[n.node_id] = tuple(supported[n.node_id])
        else:
            modes[n.node_id] = n.profile.modes if n.profile is not None else (8, 10)
    return modes


def chosen_mode(
    nodes: Sequence[BusNode],
    wanted: int | None,
    source: str,
    supported: Mapping[int, Sequence[int]] | None = None,
) -> int:
    """The cyclic mode: ``wanted`` (a config's or ``--mode``'s) where every drive supports
    it, else (None) the best they all support (:func:`best_mode`).

    Args:
        nodes: Drive axes.
        wanted: Mode of operation asked for, or None (auto).
        source: Where it was asked for (the config file), for the message.
        supported: As in :func:`best_mode`.

    Raises:
        BackendError: A drive does not support ``wanted``; names what each drive gives.
    """
    if wanted is None:
        return best_mode(nodes, supported)
    modes = _drive_modes(nodes, supported)
    bad = {nid: list(m) for nid, m in modes.items() if wanted not in m}
    if bad:
        raise BackendError(
            f"mode {wanted} ({MODE_NAMES[wanted]}, config {source}) is not supported by every "
            f"drive; 0x6502 gives {bad}"
        )
    return wanted
