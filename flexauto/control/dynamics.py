"""The modified Newton-Euler term ``NE*`` of the passivity-based controller.

``NE*(q, q̇, q̇_a, q̈_a) = M(q) q̈_a + C(q, q̇) q̇_a + g(q) + f(q̇_a)``

pinocchio has no modified RNEA, so ``NE*`` is assembled from its exact building blocks: the
joint-space inertia ``M`` (CRBA, armature included), the Coriolis matrix ``C`` of
``computeCoriolisMatrix`` (the Christoffel form, so ``Ṁ − 2C`` is skew-symmetric: the
property the passivity proof needs), the gravity ``g`` and the module friction ``f``
(viscous + tanh-smoothed Coulomb). Friction is evaluated at ``q̇_a``: with ``r = q̇_a − q̇``
and a monotone friction law, ``rᵀ(f(q̇_a) − f(q̇)) ≥ 0``, so the compensation never feeds
energy into the closed loop (and does not chatter with encoder noise on ``q̇``). With
``q̇_a = q̇`` it reduces to the ordinary inverse dynamics ``rnea(q, q̇, q̈) + f(q̇)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.control.model import ControlModel

__all__ = ["DynamicsTerms", "ModifiedNewtonEuler"]


class DynamicsTerms(NamedTuple):
    """The terms of ``NE*`` over all model joints.

    Attributes:
        M: Inertia matrix [kg m²].  # (nv, nv)
        C: Coriolis matrix, ``C(q, q̇)`` [kg m²/s].  # (nv, nv)
        g: Gravity torque [N m].  # (nv,)
        friction: Friction torque at ``q̇_a`` [N m].  # (nv,)
        tau: ``M q̈_a + C q̇_a + g + friction`` [N m].  # (nv,)
    """

    M: np.ndarray
    C: np.ndarray
    g: np.ndarray
    friction: np.ndarray
    tau: np.ndarray


class ModifiedNewtonEuler:
    """``NE*`` of one assembly (full model: arm and tool joints).

    Args:
        arm: The controller's model (with its payload / friction mismatch).
        coulomb_smoothing: Velocity scale of the tanh Coulomb term [rad/s].
    """

    def __init__(self, arm: ControlModel, coulomb_smoothing: float = 0.01) -> None:
        self.arm = arm
        self.smoothing = float(coulomb_smoothing)
        self._data = arm.model.createData()
        self._coulomb = arm.robot.coulomb
        self._viscous = arm.robot.viscous
        self._lower = np.tril_indices(arm.nv, -1)
        # as floats for the controller's fused tick (flexauto.control.fused_tick)
        self._coulomb_f = np.asarray(self._coulomb, dtype=float).tolist()
        self._viscous_f = np.asarray(self._viscous, dtype=float).tolist()

    def friction(self, qd: npt.ArrayLike) -> np.ndarray:
        """Viscous + smoothed Coulomb friction [N m].  # (nv,)"""
        v = np.asarray(qd, dtype=float)
        return self._viscous * v + self._coulomb * np.tanh(v / self.smoothing)

    def mass_matrix(self, q: npt.ArrayLike) -> np.ndarray:
        """Symmetric ``M(q)`` [kg m²] (pinocchio's CRBA fills the upper triangle).  # (nv, nv)"""
        M = np.array(pin.crba(self.arm.model, self._data, np.asarray(q, dtype=float)))
        M[self._lower] = M.T[self._lower]
        return M

    def terms(
        self, q: npt.ArrayLike, qd: npt.ArrayLike, qd_a: npt.ArrayLike, qdd_a: npt.ArrayLike
    ) -> DynamicsTerms:
        """All terms of ``NE*(q, q̇, q̇_a, q̈_a)`` (full-model vectors, [rad], [rad/s])."""
        m, d = self.arm.model, self._data
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        qd_a = np.asarray(qd_a, dtype=float)
        qdd_a = np.asarray(qdd_a, dtype=float)
        M = self.mass_matrix(q)
        C = np.array(pin.computeCoriolisMatrix(m, d, q, qd))
        g = np.array(pin.computeGeneralizedGravity(m, d, q))
        f = self.friction(qd_a)
        return DynamicsTerms(M, C, g, f, M @ qdd_a + C @ qd_a + g + f)

    def tau_fast(
        self, q: np.ndarray, qd: np.ndarray, qd_a: np.ndarray, qdd_a: np.ndarray
    ) -> np.ndarray:
        """``NE*`` on float arrays, the terms not kept (the controller's tick).  # (nv,)

        The same operations as :meth:`terms` in the same order; ``crba``'s binding returns
        the full symmetric ``M`` (pinocchio 4), so no triangle is copied.
        """
        m, d = self.arm.model, self._data
        M = pin.crba(m, d, q)
        C = pin.computeCoriolisMatrix(m, d, q, qd)
        g = pin.computeGeneralizedGravity(m, d, q)
        f = self._viscous * qd_a + self._coulomb * np.tanh(qd_a / self.smoothing)
        return M @ qdd_a + C @ qd_a + g + f

    def __call__(
        self, q: npt.ArrayLike, qd: npt.ArrayLike, qd_a: npt.ArrayLike, qdd_a: npt.ArrayLike
    ) -> np.ndarray:
        """``NE*(q, q̇, q̇_a, q̈_a)`` [N m].  # (nv,)"""
        return self.terms(q, qd, qd_a, qdd_a).tau
