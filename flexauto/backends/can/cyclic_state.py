"""What the cyclic master of a :class:`~flexauto.backends.can.plant.CanPlant` keeps.

The limits commands are clamped to, the state estimate from the drives' transmit PDOs, the
per-node reception records supervision reads (:mod:`~flexauto.backends.can.supervise`), the
injected master-side faults, the stop in progress and the cycle counters. Set up once per
plant; the exchange (:mod:`~flexauto.backends.can.cyclic_io`), the stop
(:mod:`~flexauto.backends.can.cyclic_stop`), the statistics
(:mod:`~flexauto.backends.can.cyclic_stats`) and the cycle itself
(:mod:`~flexauto.backends.can.cyclic`) work on it.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from flexauto.backends.can.faults import CanFault
from flexauto.backends.can.inject import Injection
from flexauto.backends.can.layout import AxisLimits, node_pdos

if TYPE_CHECKING:
    from flexauto.backends.can.plant import CanPlant

__all__ = ["CyclicState"]


class CyclicState:
    """The cyclic master's state (one per plant); see the module docstring.

    Args:
        plant: The plant whose drives are exchanged with.
        limits: Limits per drive axis (drive order).
        q0: Start estimate (model order) [rad] or [m].
        inject: Faults to inject (the master-side ones are used: overrun, master-silent).
    """

    def __init__(
        self,
        plant: CanPlant,
        limits: list[AxisLimits],
        q0: np.ndarray,
        inject: tuple[Injection, ...],
    ) -> None:
        self.p, cfg = plant, plant.config
        self.period = cfg.period
        self.drives = plant.drives
        self.idx = np.array([d.joint_index for d in self.drives], dtype=int)
        self.units = [d.units for d in self.drives]
        self._init_limits(limits, plant.speed_scale)
        self.k, self.t = 0, 0.0
        self.q, self.qd = q0.copy(), np.zeros_like(q0)
        self.tau = np.zeros(len(self.drives))
        self.tau_actual = np.full_like(q0, np.nan)  # 0x6077 where a transmit PDO maps it
        self.position_target: np.ndarray | None = None
        self._pos_prev = self.q[self.idx].copy()
        self._init_reception(plant)
        self.overruns = sorted(i.t for i in inject if i.kind == "overrun")
        self.silent_at = min((i.t for i in inject if i.kind == "master-silent"), default=None)
        self.silent = False
        self.mode = plant.mode
        self.profiled = any(d.profile is not None for d in self.drives)
        self._hb_last = -1.0
        self.error_times: list[float] = []
        self._init_stop()
        self.frames_tx = {d.node_id: 0 for d in self.drives}
        self._cycles_short = 0
        self.frames_rx = {d.node_id: 0 for d in self.drives}
        self._init_nodes(plant)
        self._init_clock()
        self.fault: CanFault | None = None

    def _init_limits(self, lim: list[AxisLimits], speed_scale: float) -> None:
        """Position, velocity and torque limits (drive axis order) and which axes hold."""
        self.lower = np.array([x.lower for x in lim])
        self.upper = np.array([x.upper for x in lim])
        self.vmax = np.array([x.velocity for x in lim]) * speed_scale
        self.tmax = np.array([x.torque for x in lim])
        self.hold = np.array([not d.brake for d in self.drives])

    def _init_reception(self, plant: CanPlant) -> None:
        """Per node: the cycle of the last transmit PDO, its statusword, missed-PDO counts,
        the time of the last heartbeat; the EMCY messages received."""
        self.rx_k = {d.node_id: 0 for d in self.drives}
        self.sw = {d.node_id: 0 for d in self.drives}
        self.missed = {d.node_id: 0 for d in self.drives}
        self.missed_total = 0
        self.hb = {n.node_id: 0.0 for n in plant.nodes}
        self.emcy: list[tuple[int, int, int]] = []  # (node id, error code, cycle received)

    def _init_stop(self) -> None:
        """No fault detected, no stop in progress."""
        self.pending: CanFault | None = None  # detected, stop in progress
        self._fault_q: np.ndarray | None = None
        self._fault_t = 0.0
        self._rest_count = 0
        self._max_speed: np.ndarray | None = None
        self.stop: dict[str, object] | None = None

    def _init_nodes(self, plant: CanPlant) -> None:
        """The drive nodes, their axes and their PDO layouts."""
        self._slots: dict[int, list[int]] = {}  # node id -> its axes (drive order)
        for i, d in enumerate(self.drives):
            self._slots.setdefault(d.node_id, []).append(i)
        self.node_ids = list(self._slots)
        self._pdos = {
            nid: node_pdos(self.drives[s[0]], plant.config, plant.mode)
            for nid, s in self._slots.items()
        }
        # where each node's transmit PDO carries 0x6077 torque actual (None: it does not)
        self._torque_at = {
            nid: pdos[1].objects.index((0x6077, 0)) if (0x6077, 0) in pdos[1].objects else None
            for nid, pdos in self._pdos.items()
        }
        self._got = 0
        self._expect = 0

    def _init_clock(self) -> None:
        """The monotonic clock and the first SYNC deadline."""
        self._t0 = time.monotonic()
        self._deadline = self._t0 + self.period
        self.sync_times: list[float] = []
        self.deadline_misses = 0
        self._missed_deadline = False
        self.stopped = False

    def now(self) -> float:
        """Supervision clock [s]: plant time in lock-step, monotonic time in real time."""
        return time.monotonic() - self._t0 if self.p.realtime else self.t
