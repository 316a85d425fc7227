"""The torques position-mode drives apply, per control cycle: what a run's torque rules judge
when the drives close their own loop.

In torque mode (10) the drives apply the controller's (clamped) torques, so the run judges
those. In a position mode (7, 8) the master streams the joint reference and each drive's own
loop makes its torque: the controller's torque is never sent. The torque the drives apply
then comes from 0x6077 torque actual where each drive's transmit PDO maps it (real drives
and the twin alike, quantised to 1 per mille of the rated torque), else, on the twin, from
its drive model (exactly what it applies to the simulation); on real drives without 0x6077
in the PDO it is not known, and the run says the torque rules were not applied and why.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = ["AppliedTorque", "DriveTorque"]


class DriveTorque(NamedTuple):
    """What :func:`~flexauto.control.metrics.run_metrics` judges a position-mode run's
    torques on.

    Attributes:
        tau: Torque each drive applied per logged tick [N m] (model order, 0 for joints
            without a drive, NaN for a tick without a record); None: not reported.
            # (T, nv)
        source: Where ``tau`` comes from, or why there is none (one sentence).
        resolution: Size of one reported torque step per joint [N m] (0: exact).  # (nv,)
    """

    tau: np.ndarray | None
    source: str
    resolution: np.ndarray


class AppliedTorque:
    """A growing record of one row of applied torques per control cycle (model order).

    Args:
        n: Joints per row (the plant's model joints).
        source: Where the rows come from (one sentence).
        resolution: Size of one reported torque step per joint [N m] (0: exact).  # (n,)
    """

    def __init__(self, n: int, source: str, resolution: npt.ArrayLike) -> None:
        self.source = source
        self.resolution = np.asarray(resolution, dtype=float).copy()  # (n,)
        self._rows = np.empty((4096, n))
        self.count = 0

    def __repr__(self) -> str:
        return f"AppliedTorque({self.count} cycles x {self._rows.shape[1]} joints: {self.source})"

    def add(self, tau: npt.ArrayLike) -> None:
        """One cycle's torques [N m] (model order).  # (n,)"""
        if self.count == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        self._rows[self.count] = tau
        self.count += 1

    def rows(self, ticks: int) -> DriveTorque:
        """The first ``ticks`` cycles' rows (NaN past the last recorded cycle)."""
        tau = np.full((ticks, self._rows.shape[1]), np.nan)
        k = min(ticks, self.count)
        tau[:k] = self._rows[:k]
        return DriveTorque(tau, self.source, self.resolution)
