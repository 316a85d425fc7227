"""The cyclic exchange of a :class:`~flexauto.backends.can.plant.CanPlant` and its supervision.

Each cycle: receive PDOs (torques in mode 10, position targets in modes 7 and 8), SYNC, the
master's own heartbeat when due (the drives' consumers watch it), the drives' transmit PDOs,
supervision. After a fault the master commands quick stop and keeps cycling (the caller keeps
logging) until every axis is at rest or the stop timed out; only then
:class:`~flexauto.backends.can.faults.CanFault` is raised, carrying the stop's record: time
to rest, largest speed after the fault, drift per axis.

The parts: the state (:mod:`~flexauto.backends.can.cyclic_state`), the bus exchange
(:mod:`~flexauto.backends.can.cyclic_io`), the stop after a fault
(:mod:`~flexauto.backends.can.cyclic_stop`), the statistics
(:mod:`~flexauto.backends.can.cyclic_stats`) and the supervised conditions
(:mod:`~flexauto.backends.can.supervise`); this module runs the cycle.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from flexauto.backends.base import JointState
from flexauto.backends.can.clamp import clamp_torque
from flexauto.backends.can.cyclic_io import CyclicIO
from flexauto.backends.can.cyclic_stats import CycleStats
from flexauto.backends.can.inject import Injection
from flexauto.backends.can.layout import AxisLimits
from flexauto.backends.can.supervise import first_fault

if TYPE_CHECKING:
    from flexauto.backends.can.plant import CanPlant

__all__ = ["Cyclic"]

SAFE_STOP_CYCLES = 3
INJECTED_OVERRUN = 10.0  # periods an injected overrun makes a cycle late


class Cyclic(CyclicIO, CycleStats):
    """PDO and SYNC exchange, state estimate and fault supervision (one per plant)."""

    def __init__(
        self,
        plant: CanPlant,
        limits: list[AxisLimits],
        q0: np.ndarray,
        inject: tuple[Injection, ...],
    ) -> None:
        super().__init__(plant, limits, q0, inject)
        net = plant.network
        for nid in self.node_ids:
            net.subscribe(0x180 + nid, self._on_tpdo)
        for n in plant.nodes:
            net.subscribe(0x700 + n.node_id, self._on_heartbeat)
            net.subscribe(0x80 + n.node_id, self._on_emcy)

    # -- commands ---------------------------------------------------------------------------
    def command(self, tau: np.ndarray) -> None:
        """Clamp and keep the torques for the next cycle (drive order); ignored while
        stopping."""
        if self.pending is not None or self.fault is not None:
            return
        self.tau = clamp_torque(
            tau[self.idx],
            self.q[self.idx],
            self.qd[self.idx],
            self.lower,
            self.upper,
            self.vmax,
            self.tmax,
        )

    # -- the cycle --------------------------------------------------------------------------
    def cycle(self) -> None:
        """One control cycle and its supervision; after a fault, one cycle of the stop, and
        CanFault once every axis is at rest (or the stop timed out)."""
        if self.fault is not None:
            raise self.fault  # stopped: every later cycle reports the fault that stopped it
        late = 0.0
        if self.p.realtime and self.k == 0:  # the clock starts with the first cycle
            self._t0 = self._deadline = time.monotonic()
            self.hb = dict.fromkeys(self.hb, 0.0)
        if self.p.realtime and not self.silent:  # paced, the stop's cycles too
            self._expect = 0
            self._pump(until=self._deadline)  # heartbeats, EMCY, late PDOs while waiting
            late = max(0.0, time.monotonic() - self._deadline)
            self._deadline += self.period
            self._missed_deadline = late > self.period / 2
        if self.pending is not None:
            self._exchange(stop=True)
            self._watch_stop()
            return
        if self.silent_at is not None and self.t + 1e-9 >= self.silent_at and not self.silent:
            self.silent = True
            self._fault("master-silent", 0, "the master stopped sending (SYNC, PDOs, heartbeat)")
            return
        if self.overruns and self.t + 1e-9 >= self.overruns[0]:
            self.overruns.pop(0)
            late = INJECTED_OVERRUN * self.period
        limit = self.p.config.overrun_periods
        if late > limit * self.period:
            self._fault(
                "sync-overrun",
                0,
                f"cycle {self.k + 1} started {1000 * late:.1f} ms after its deadline (limit "
                f"{limit:g} periods of {1000 * self.period:g} ms)",
            )
            return
        self._exchange()
        if self.pending is None:
            self._supervise()

    def _supervise(self) -> None:
        found = first_fault(self)
        if found is not None:
            self._fault(*found)

    def _safe_stop(self) -> str:
        hold = self.tau.copy()
        for _ in range(SAFE_STOP_CYCLES):
            self.tau = np.where(self.hold, hold, 0.0)
            self._exchange(stop=True)
            if self.p.realtime:
                time.sleep(self.period)  # one command per SYNC period
        self.stopped = True
        return self._stop_words()

    def shutdown(self) -> None:
        """Quick stop on every drive (close)."""
        if not self.stopped and not self.silent:
            self.hold[:] = False
            self._safe_stop()

    def read(self) -> JointState:
        """The current estimate (model order)."""
        return JointState(self.t, self.q.copy(), self.qd.copy())
