"""Controller gains with documented defaults, settable per run.

The defaults are generated, not tuned per assembly: the tracker's ``K`` is a bandwidth times
the diagonal of the mass matrix at the rest pose, so the same numbers fit a 40 N m wrist and
a 75 N m shoulder module (reflected rotor inertia included). On an arm without rotor inertia
that ``K`` can exceed what the control period holds stable; the tracker then caps it
(:data:`~flexauto.control.tracker.STABILITY_BUDGET`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from flexauto.errors import ControlError

__all__ = ["Gains"]


@dataclass(frozen=True)
class Gains:
    """Gains of the CLIK (paper eqs. 1-2), the passivity-based tracker and the tool.

    Attributes:
        kp: Task-space position gain ``K_p`` [1/s²].
        kv: Task-space velocity gain ``K_v`` [1/s].
        ko: Orientation gain ``K_o`` on the quaternion error ``e_o`` [1/s²].
        kw: Angular velocity gain ``K_ω`` [1/s].
        kappa: Null-space damping ``κ`` of redundant assemblies [1/s].
        dls_sigma: Smallest singular value of ``J`` below which the pseudo-inverse switches
            to damped least squares.
        dls_lambda: Largest damping factor ``λ`` of the damped least squares (reached at
            ``σ_min = 0``).
        tracker_bandwidth: ``K = tracker_bandwidth · diag(M(q_rest))`` [1/s], scaled down
            where the control period could not hold it stable (an arm without rotor inertia:
            :func:`~flexauto.control.tracker.sampled_gain`).
        k_v: Joint-space gain ``K_V`` of ``q̇_a`` and ``r`` [1/s]. A steady disturbance
            torque ``d`` leaves ``e = d / (K K_V)``: 100 (was 60) holds the door's sliding
            friction at the ranked speed (10-15 N at the pen tip) to a 0.21 mm RMS error.
        coulomb_smoothing: Velocity scale of the tanh Coulomb compensation [rad/s].
        ik_tolerance: Start-up IK convergence threshold, position [m] (and [rad]).
        p2p_speed_scale: Fraction of each joint's velocity / acceleration limit used by the
            start-up point-to-point motion.
        grip_kp: Finger position gain [N/m]; grip_kd: finger damping [N s/m];
        grip_force: finger force limit, i.e. the squeeze force [N].
        contact_feedforward: Add ``Jᵀ`` times the task's expected contact wrench.
    """

    kp: float = 900.0
    kv: float = 60.0
    ko: float = 900.0
    kw: float = 60.0
    kappa: float = 10.0
    dls_sigma: float = 0.02
    dls_lambda: float = 0.05
    tracker_bandwidth: float = 150.0
    k_v: float = 100.0
    coulomb_smoothing: float = 0.01
    ik_tolerance: float = 1e-6
    p2p_speed_scale: float = 0.5
    grip_kp: float = 4000.0
    grip_kd: float = 40.0
    grip_force: float = 20.0
    contact_feedforward: bool = True

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool):
                continue
            if not value > 0:
                raise ControlError(f"gain {f.name}={value!r} must be positive")
        if self.p2p_speed_scale > 1.0:
            raise ControlError(f"p2p_speed_scale={self.p2p_speed_scale} must be <= 1")

    @classmethod
    def default(cls) -> Gains:
        """The documented defaults."""
        return cls()

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> Gains:
        """From a mapping such as ``{"kp": 400, "k_v": 20}``; unknown names are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ControlError(f"unknown gain(s) {unknown}; known: {sorted(names)}")
        return cls(**dict(values))

    def with_(self, **changes: Any) -> Gains:
        """A copy with some gains changed."""
        return self.from_mapping({**dataclasses.asdict(self), **changes})

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (for ``run.json``)."""
        return dataclasses.asdict(self)
