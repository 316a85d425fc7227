"""The margin the run keeps from each joint's position limits, per joint and in its own unit.

The controller's CLIK clips its reference (and its start-up IK solves) inside
``[lower + m, upper − m]``; ``flexauto check`` asks the same of the poses it accepts, so that
what it calls feasible is what the run can start and track. One rule for every joint:
``m = min(cap, fraction · (upper − lower))``, the cap in the joint's unit ([rad] for a
revolute joint, [m] for a prismatic one). A 0.06 m stroke keeps 3 mm from each end (a fixed
0.02 would keep only its middle third); every revolute joint of a range over 0.4 rad keeps
0.02 rad, as the run always did.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from flexauto.errors import AssemblyError

__all__ = ["CLIK_MARGIN", "GUARD_MARGIN", "limit_margin", "margin_depth"]

CLIK_MARGIN = (0.02, 0.05)
"""``(cap, fraction)`` of the margin the CLIK and the start-up IK keep inside the limits."""

GUARD_MARGIN = (0.05, 0.125)
"""``(cap, fraction)`` of the excursion beyond a limit the controller's guard allows."""


def limit_margin(
    lower: npt.ArrayLike, upper: npt.ArrayLike, cap: float = 0.02, fraction: float = 0.05
) -> np.ndarray:
    """``min(cap, fraction · (upper − lower))`` per joint.

    Args:
        lower: Lower position limits [rad] or [m].  # (n,)
        upper: Upper position limits, each above its lower one.  # (n,)
        cap: Largest margin, in each joint's unit.
        fraction: Largest share of the range.

    Returns:
        The margins, each in its joint's unit.  # (n,)

    Raises:
        AssemblyError: ``cap`` or ``fraction`` is negative or not finite, ``fraction`` is
            0.5 or more (nothing of the range would be left), or a joint's upper limit is
            below its lower one.
    """
    if not (np.isfinite(cap) and cap >= 0):
        raise AssemblyError(f"limit margin cap={cap!r} must be finite and >= 0")
    if not (np.isfinite(fraction) and 0 <= fraction < 0.5):
        raise AssemblyError(f"limit margin fraction={fraction!r} must be in [0, 0.5)")
    span = np.asarray(upper, dtype=float) - np.asarray(lower, dtype=float)  # (n,)
    if np.any(span < 0):
        j = int(np.argmax(span < 0))
        raise AssemblyError(
            f"joint {j}: upper limit {float(np.ravel(upper)[j])!r} below lower "
            f"{float(np.ravel(lower)[j])!r}; "
            "limits must satisfy lower <= upper"
        )
    return np.minimum(cap, fraction * span)


def margin_depth(
    q: npt.ArrayLike, lower: npt.ArrayLike, upper: npt.ArrayLike, margin: npt.ArrayLike
) -> np.ndarray:
    """How far each joint of ``q`` lies inside its limit ``margin`` (> 0: inside, or beyond
    the limit), in each joint's unit; ``q`` one configuration (n,) or several (k, n)."""
    q = np.asarray(q, dtype=float)
    lo = np.asarray(lower, dtype=float) + margin
    hi = np.asarray(upper, dtype=float) - margin
    return np.maximum(lo - q, q - hi)  # like q
