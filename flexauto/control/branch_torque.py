"""The torque a start-up branch needs: ``|τ| / τ_peak`` of an arm state, and along the
ranked joint path.

:func:`torque_ratio` is the start-up planner's inverse dynamics (pinocchio's RNEA, the
modules' friction and the expected tool wrench weighted by the reference's ``contact``
signal), on the dry run's CLIK states, the start-up move and :class:`RankedPath`, the joint
path synthesis verified (the ranked time law's ``q, q̇, q̈`` on the reference's samples).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.control.model import ControlModel
from flexauto.control.reference import TaskReference
from flexauto.control.time_law import TimeLaw

__all__ = ["RankedPath", "Torque", "torque_ratio"]

Torque = Callable[[np.ndarray, np.ndarray, np.ndarray, int], float]


def torque_ratio(
    arm: ControlModel, reference: TaskReference, wrench_tcp: npt.ArrayLike | None
) -> Torque:
    """``torque(q, qd, qdd, k)``: the largest ``|τ| / τ_peak`` over the arm joints for the arm
    state ``q, qd, qdd`` (n,) each [rad, rad/s, rad/s²]: inverse dynamics, friction and, at a
    reference sample ``k >= 0``, the expected tool wrench weighted by the ``contact`` signal."""
    model, data = arm.model, arm.model.createData()
    idx, peak = arm.arm, arm.peak_torque[arm.arm]
    wrench = None if wrench_tcp is None else np.asarray(wrench_tcp, dtype=float)
    fric = arm.robot

    def torque(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, k: int) -> float:
        qf = arm.full_q(q)
        vf, af = np.zeros(arm.nv), np.zeros(arm.nv)
        vf[idx], af[idx] = qd, qdd
        tau = pin.rnea(model, data, qf, vf, af)[idx] + fric.friction(vf)[idx]
        if wrench is not None and k >= 0:
            weight = reference.signal("contact", k)
            if weight:
                J = pin.computeFrameJacobian(
                    model, data, qf, arm.robot.tcp_frame, pin.LOCAL_WORLD_ALIGNED
                ).reshape(6, -1)  # (6, nv): pinocchio gives (6,) when nv = 1
                pose = arm.robot.tcp_pose(qf, data)
                R = pose.rotation
                w = weight * wrench
                tau = tau + J[:, idx].T @ np.concatenate([R @ w[:3], R @ w[3:]])
        return float(np.max(np.abs(tau) / peak))

    return torque


class RankedPath(NamedTuple):
    """The ranked joint path on the reference's samples (arm joints)."""

    k: np.ndarray  # (N,) the reference sample at each path sample (the contact weight's)
    q: np.ndarray  # (N, n) [rad]
    qd: np.ndarray  # (N, n) [rad/s]
    qdd: np.ndarray  # (N, n) [rad/s²]
    track: np.ndarray  # (len(reference), n) the path at every reference sample [rad]

    @classmethod
    def of(
        cls, arm: ControlModel, reference: TaskReference, law: TimeLaw | None
    ) -> RankedPath | None:
        """``law``'s joint path, or None when it has none (or no ``q̇, q̈``)."""
        if law is None or law.q is None or law.qd is None or law.qdd is None:
            return None
        idx = arm.arm
        k = np.clip(np.rint((law.t - reference.t[0]) / reference.dt), 0, len(reference) - 1)
        track = law.joint_path(reference.t - reference.t[0])
        assert track is not None  # law.q is not None
        return cls(k.astype(int), law.q[:, idx], law.qd[:, idx], law.qdd[:, idx], track[:, idx])

    def torque_ratio(self, torque: Torque, ratio: float) -> float:
        """The largest of ``ratio`` and ``torque`` along the path."""
        for k, q, qd, qdd in zip(self.k.tolist(), self.q, self.qd, self.qdd, strict=True):
            ratio = max(ratio, torque(q, qd, qdd, k))
        return ratio
