"""A canopen ``Network`` whose frames are cheap to copy (python-can's virtual bus deep-copies
every frame for every receiver; our frames are never modified after sending)."""

from __future__ import annotations

import can
import canopen

__all__ = ["FastNetwork"]

_SLOTS = [s for s in can.Message.__slots__ if s != "__weakref__"]


class _Frame(can.Message):
    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, object] | None = None) -> _Frame:
        new = _Frame.__new__(_Frame)
        for name in _SLOTS:
            setattr(new, name, getattr(self, name))
        return new


class FastNetwork(canopen.Network):
    """canopen's Network, sending :class:`_Frame` messages; receive thread stops in 10 ms."""

    NOTIFIER_CYCLE = 0.01

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        """Send one standard (or extended, for ids above 0x7FF) frame."""
        if not self.bus:
            raise RuntimeError("Not connected to CAN bus")
        msg = _Frame(
            arbitration_id=can_id,
            is_extended_id=can_id > 0x7FF,
            data=data,
            is_remote_frame=remote,
            check=False,
        )
        with self.send_lock:
            self.bus.send(msg)
