"""Faults that stop a CAN run: what they are and the exception that carries them."""

from __future__ import annotations

from typing import Literal

__all__ = ["EXIT_FAULT", "CanFault", "FaultKind"]

EXIT_FAULT = 4

FaultKind = Literal[
    "drive-fault",
    "emcy",
    "heartbeat",
    "node-timeout",
    "missed-pdo",
    "sync-overrun",
    "bus-error",
    "master-silent",
]


class CanFault(Exception):  # noqa: N818 - the name the run command and users see
    """A fault during cyclic operation; the plant has already brought the robot to a safe stop.

    Not a :class:`~flexauto.errors.FlexautoError` (bad input, exit 2): the caller saves
    its log up to this moment and exits with :attr:`exit_code` (4).

    Attributes:
        kind: What went wrong.
        node: Node id it concerns (0: the bus or the master).
        t: Plant time of detection [s].
        detail: One line naming the node and the fault.
        exit_code: 4.
        stop: The stop's record once every axis came to rest (time to rest, largest speed
            after the fault, drift per axis), else None.
    """

    exit_code = EXIT_FAULT
    stop: dict[str, object] | None = None

    def __init__(self, kind: FaultKind, node: int, t: float, detail: str) -> None:
        self.kind, self.node, self.t, self.detail = kind, node, t, detail
        where = f"node {node}" if node else "bus"
        super().__init__(f"CAN fault ({kind}) at t = {t:.3f} s, {where}: {detail}; safe stop done")
