"""A canopen ``Network`` whose frames cost nothing to copy, and an in-process bus pair.

python-can's virtual bus deep-copies every frame for every receiver, which is most of the
cost of a lock-step cycle. Frames sent here are never modified after sending and the
virtual bus only sets ``timestamp``, ``channel`` and ``is_rx`` on the copy (the same values
for every receiver), so a frame may safely be its own copy.

:func:`bus_pair` goes further for a lock-step twin and its master in one process: two
python-can buses where a frame sent on one end is received, as the same object, on the
other (a deque under a condition variable: no queue, no copy, no broadcast to others).
"""

from __future__ import annotations

import collections
import threading
import time
from typing import TYPE_CHECKING

import can
import canopen

from flexauto.errors import BackendError

if TYPE_CHECKING:
    from flexauto.backends.can.config import CanConfig

__all__ = ["FastNetwork", "PairBus", "bus_pair", "connect_network"]


def connect_network(network: canopen.Network, config: CanConfig, note: str = "") -> None:
    """Connect ``network`` to the bus ``config`` names.

    Raises:
        BackendError: The interface cannot be opened (naming it, the config and ``note``).
    """
    try:
        network.connect(
            interface=config.interface,
            channel=config.channel,
            bitrate=config.bitrate,
            receive_own_messages=False,
        )
    except Exception as exc:  # python-can: CanError, OSError, ImportError, ValueError
        raise BackendError(
            f"cannot open CAN interface {config.interface}:{config.channel} (config "
            f"{config.source}): {type(exc).__name__}: {exc}{note}"
        ) from None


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


class PairBus(can.BusABC):
    """One end of an in-process bus pair (see :func:`bus_pair`)."""

    def __init__(self, channel: str = "pair", **kwargs: object) -> None:
        self._inbox: collections.deque[can.Message] = collections.deque()
        self._cv = threading.Condition()
        self.peer: PairBus | None = None
        self.channel_info = f"in-process pair {channel}"
        super().__init__(channel=channel)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver ``msg`` to the other end."""
        peer = self.peer
        if peer is None:
            return  # the other end closed (shutting down): nobody is listening
        msg.timestamp = time.time()
        with peer._cv:
            peer._inbox.append(msg)
            peer._cv.notify()

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        with self._cv:
            if not self._inbox and timeout != 0.0:
                self._cv.wait(timeout)
            if self._inbox:
                return self._inbox.popleft(), False
        return None, False

    def shutdown(self) -> None:
        """Close this end (what the other end sends from now on goes nowhere)."""
        if self.peer is not None:
            self.peer.peer = None
        self.peer = None
        super().shutdown()


def bus_pair(channel: str = "pair") -> tuple[PairBus, PairBus]:
    """Two connected in-process buses ``(twin end, master end)``."""
    a, b = PairBus(channel), PairBus(channel)
    a.peer, b.peer = b, a
    return a, b
