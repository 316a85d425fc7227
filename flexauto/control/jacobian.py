"""Frame Jacobians as (6, nv) matrices, also on a model with one velocity DOF.

pinocchio's bindings (eigenpy) return a one-column matrix as a vector: on a model with
``nv = 1`` (one arm joint and a rigid tool) ``getFrameJacobian`` and
``computeFrameJacobian`` give a (6,) array, and ``J[:, cols]`` or ``J.T @ F`` break (an
IndexError, or a scalar where a torque vector is expected). The controller's ticks bind
their library calls once, when they are built; :func:`six_by_nv` picks the call once per
model, so an arm with ``nv >= 2`` keeps pinocchio's own function (nothing added per tick,
the tick bit for bit as before) and only a one-DOF model pays for a reshape.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["six_by_nv"]


def six_by_nv(jacobian: Callable[..., np.ndarray], nv: int) -> Callable[..., np.ndarray]:
    """``jacobian`` itself for ``nv >= 2``, else a call returning its result as (6, 1).

    Args:
        jacobian: A pinocchio frame-Jacobian function (``getFrameJacobian``,
            ``computeFrameJacobian``).
        nv: The model's velocity dimension.

    Returns:
        A function with ``jacobian``'s arguments whose result is (6, nv): a view of
        pinocchio's array (the same values, the same memory).
    """
    if nv >= 2:
        return jacobian

    def one_column(*args: Any) -> np.ndarray:
        return jacobian(*args).reshape(6, 1)  # (6,) -> (6, 1), a view

    return one_column
