"""Where the object should end up, and how far from it it did."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from flexauto.geometry import SE3

__all__ = ["object_target", "placement_error"]


def object_target(initial_pose: npt.ArrayLike, pick: SE3, place: SE3) -> SE3:
    """The object's target: its initial pose carried from the pick to the place frame.

    Args:
        initial_pose: Object pose where it rests before the pick
            ``[x, y, z, qw, qx, qy, qz]``.  # (7,)
        pick: Pick frame (world).
        place: Place frame (world).
    """
    p = np.asarray(initial_pose, dtype=float)
    return place @ pick.inverse() @ SE3.from_pos_quat(p[:3], p[3:])


def placement_error(final_pose: npt.ArrayLike, target: SE3) -> dict[str, float]:
    """Position error [mm] and rotation angle [deg] of the final object pose (7,)."""
    p = np.asarray(final_pose, dtype=float)
    actual = SE3.from_pos_quat(p[:3], p[3:])
    delta = target.inverse() @ actual
    cos = (np.trace(delta.rotation) - 1.0) / 2.0
    return {
        "position_error_mm": float(np.linalg.norm(actual.translation - target.translation) * 1e3),
        "angle_error_deg": float(np.rad2deg(np.arccos(np.clip(cos, -1.0, 1.0)))),
        "final_position": actual.translation.tolist(),
        "target_position": target.translation.tolist(),
    }
