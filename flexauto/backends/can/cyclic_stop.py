"""The cyclic master's stop after a fault, and its record.

When supervision trips, the master commands quick stop (drives with a brake) or freezes the
held torque (drives without one) and keeps cycling, so the caller keeps logging, until every
axis is at rest for ``REST_CYCLES`` cycles or ``STOP_TIMEOUT`` passed; only then
:class:`~flexauto.backends.can.faults.CanFault` is raised, carrying the stop's record: time
to rest, largest speed after the fault, drift per axis. A silent master leaves the drives to
their own master-loss reaction.
"""

from __future__ import annotations

import numpy as np

from flexauto.backends.can.cyclic_state import CyclicState
from flexauto.backends.can.faults import CanFault, FaultKind

__all__ = ["REST_CYCLES", "REST_SPEED", "STOP_TIMEOUT", "FaultStop"]

STOP_TIMEOUT = 1.0  # [s] after a fault: raise even if not every axis is at rest
REST_SPEED = 0.01  # [rad/s] (or m/s): an axis slower than this is at rest
REST_CYCLES = 5  # consecutive cycles every axis must be at rest


class FaultStop(CyclicState):
    """Starting, watching and recording the stop after a fault (a part of
    :class:`~flexauto.backends.can.cyclic.Cyclic`)."""

    def _speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and speeds of the drive axes for the stop record: the twin's exact
        state in lock-step, else the bus estimate."""
        s = self.p.true_state()
        return np.asarray(s.q)[self.idx], np.asarray(s.qd)[self.idx]

    def _stop_action(self) -> str:
        """Freeze the held torques; say what the stop does."""
        self.tau = np.where(self.hold, self.tau, 0.0)
        return self._stop_words()

    def _stop_words(self) -> str:
        """Which nodes quick-stop and which hold torque, in words."""
        quick = [d.node_id for d, h in zip(self.drives, self.hold, strict=True) if not h]
        held = [d.node_id for d, h in zip(self.drives, self.hold, strict=True) if h]
        return f"quick stop on nodes {quick}" + (f", holding torque on {held}" if held else "")

    def _fault(self, kind: FaultKind, node: int, detail: str) -> None:
        """Start the stop: quick stop from now on, CanFault once all axes are at rest."""
        t = self.t
        if self.silent:
            action = "drives left to their master-loss reaction (0x1016 / 0x6007)"
        else:
            action = self._stop_action()
        self.pending = CanFault(kind, node, t, f"{detail}; {action}")
        self._fault_t = t
        self._fault_q, qd = self._speeds()
        self._max_speed = np.abs(qd)
        self._rest_count = 0
        self._watch_stop()

    def _watch_stop(self) -> None:
        """One cycle of the stop: raise the CanFault once at rest or timed out."""
        assert self.pending is not None and self._fault_q is not None
        assert self._max_speed is not None
        q, qd = self._speeds()
        self._max_speed = np.maximum(self._max_speed, np.abs(qd))
        self._rest_count = self._rest_count + 1 if np.all(np.abs(qd) < REST_SPEED) else 0
        elapsed = self.t - self._fault_t
        at_rest = self._rest_count >= REST_CYCLES
        if not at_rest and elapsed < STOP_TIMEOUT:
            return
        rest_t = max(0.0, elapsed - (REST_CYCLES - 1) * self.period) if at_rest else None
        self.stop = {
            "fault_t_s": self._fault_t,
            "at_rest": at_rest,
            "time_to_rest_s": rest_t,
            "max_speed_after_fault": self._max_speed.round(6).tolist(),
            "drift": (q - self._fault_q).round(6).tolist(),
            "axes": [d.node_id for d in self.drives],
        }
        self.stopped = True
        fault = self.pending
        self.pending = None
        rest = f"at rest after {rest_t:.3f} s" if at_rest else "NOT at rest after the timeout"
        self.fault = CanFault(fault.kind, fault.node, fault.t, f"{fault.detail}; {rest}")
        self.fault.stop = self.stop
        raise self.fault
