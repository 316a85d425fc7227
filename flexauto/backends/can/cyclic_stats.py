"""The cyclic master's statistics, as ``run.json`` ``can.stats`` reports them.

Cycles, missed transmit PDOs and cycles, deadline misses, the SYNC period and its jitter
(wall clock in real time; in lock-step the host's pace, with no deadline), error frames and
frames sent / received / lost per drive node.
"""

from __future__ import annotations

import numpy as np

from flexauto.backends.can.cyclic_state import CyclicState

__all__ = ["CycleStats"]


class CycleStats(CyclicState):
    """The statistics of the cycles so far (a part of
    :class:`~flexauto.backends.can.cyclic.Cyclic`)."""

    def stats(self) -> dict[str, object]:
        """Cycle statistics: cycles, missed PDOs and cycles, deadline misses, SYNC period and
        jitter [s], error frames, frames sent / received / lost per node."""
        periods = np.diff(self.sync_times) if len(self.sync_times) > 1 else np.zeros(1)
        nominal = self.period if self.p.realtime else float(np.mean(periods))
        jitter = np.abs(periods - nominal)
        return {
            "cycles": self.k,
            "missed_pdos": self.missed_total,
            "missed_cycles": self._missed_cycles(),
            "deadline_misses": self.deadline_misses,
            "p99_period_s": float(np.percentile(periods, 99)),
            "mean_period_s": float(np.mean(periods)),
            "sync_jitter_s": {
                "clock": "wall" if self.p.realtime else "host (lock-step, no deadline)",
                "p50": float(np.percentile(jitter, 50)),
                "p99": float(np.percentile(jitter, 99)),
                "max": float(np.max(jitter)),
            },
            "error_frames": len(self.error_times),
            "frames": {
                str(nid): {
                    "sent": self.frames_tx.get(nid, 0),
                    "received": self.frames_rx.get(nid, 0),
                    "lost": max(0, self.k - self.frames_rx.get(nid, 0)),
                }
                for nid in self.node_ids
            },
        }

    def _missed_cycles(self) -> int:
        """Cycles in which at least one drive's transmit PDO did not arrive."""
        return self._cycles_short
