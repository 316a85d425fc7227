"""The tool (gripper) law: a parallel gripper's two finger drives, synchronised.

A real parallel gripper keeps its fingers symmetric about the tool axis: by a rack and pinion
that couples them mechanically, or by a synchronising law between its two drives. The twin's
fingers are two independent slides (``modules_xml/gripper.xml``), so the law synchronises them:

* the **squeeze** (common mode): a PD of the fingers' mean towards
  ``lower + grip · (upper − lower)``, force-limited at ``grip_force``: closing on an object the
  fingers stall on it and squeeze with that force [N];
* the **centring** (differential mode): the same PD gains on each finger's offset from that
  mean (``q_i − mean q``), not limited by ``grip_force``: it pulls the pair back to symmetric
  about the tcp whenever a load pushes the squeezed object sideways;
* each finger's force is then clipped at its drive's peak force.

Before, each finger had its own force-limited PD: squeezing an object both sat at their limit,
so nothing held the pair and the object centred. A transport's sideways loads walked the pair
until one finger reached its open stop (``flexauto demo`` pick-and-place: fingers 5.2 / 5.2 mm
to 11.1 / 0.0 mm, the cube 5.5 mm off the tcp). With one finger (or fingers at one position)
the law is the old one: the squeeze alone.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from flexauto.control.gains import Gains
from flexauto.control.model import ControlModel

__all__ = ["GripperLaw"]


class GripperLaw:
    """Finger slides follow the task's ``grip`` signal (0 open, 1 closed), kept symmetric.

    ``e = lower + grip · (upper − lower) − q``, ``s = clip(k_p mean(e) − k_d mean(q̇), ±F)``,
    ``u_i = clip(s + k_p (e_i − mean e) − k_d (q̇_i − mean q̇), ±peak_i)`` with
    ``F = min(grip_force, peak)``: the squeeze ``s`` [N] on every finger plus a centring force
    on the fingers' difference (see the module docstring).
    """

    def __init__(self, arm: ControlModel, gains: Gains) -> None:
        self.idx = arm.grippers
        self.lower = arm.lower[self.idx]
        self.upper = arm.upper[self.idx]
        self.kp, self.kd = gains.grip_kp, gains.grip_kd
        self.peak = arm.peak_torque[self.idx]  # (g,) [N]
        self.limit = np.minimum(gains.grip_force, self.peak)  # (g,) the squeeze limit [N]
        # plain floats for the per-tick call (a handful of fingers: numpy's per-call cost
        # would be most of it)
        self._rows = [
            (int(i), float(lo), float(hi - lo), float(pk))
            for i, lo, hi, pk in zip(self.idx, self.lower, self.upper, self.peak, strict=True)
        ]
        self._squeeze_limit = float(self.limit.min()) if self.idx.size else 0.0

    def __call__(self, q: npt.ArrayLike, qd: npt.ArrayLike, grip: float) -> np.ndarray:
        """Finger forces [N] for measured full-model ``q, q̇``.  # (g,)"""
        rows = self._rows
        if not rows:
            return np.zeros(0)
        g = min(max(float(grip), 0.0), 1.0)
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        err = [lo + g * span - float(q[i]) for i, lo, span, _ in rows]
        vel = [float(qd[i]) for i, _, _, _ in rows]
        n = len(rows)
        err_mean, vel_mean = sum(err) / n, sum(vel) / n
        kp, kd, lim = self.kp, self.kd, self._squeeze_limit
        squeeze = min(max(kp * err_mean - kd * vel_mean, -lim), lim)
        out = np.empty(n)
        for k, (e, v, row) in enumerate(zip(err, vel, rows, strict=True)):
            u = squeeze + kp * (e - err_mean) - kd * (v - vel_mean)  # + the centring
            out[k] = min(max(u, -row[3]), row[3])
        return out
