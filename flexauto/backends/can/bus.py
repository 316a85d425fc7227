"""A canopen ``Network`` whose frames cost nothing to copy.

python-can's virtual bus deep-copies every frame for every receiver, which is most of the
cost of a lock-step cycle. Frames sent here are never modified after sending and the
virtual bus only sets ``timestamp``, ``channel`` and ``is_rx`` on the copy (the same values
for every receiver), so a frame may safely be its own copy.
"""

from __future__ import annotations

import can
import canopen

__all__ = ["FastNetwork"]


class _Frame(can.Message):
    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, object] | None = None) -> _Frame:
        return self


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
