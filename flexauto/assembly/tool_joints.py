"""The tool's joints of an assembly and the tool convention, decided here and nowhere else.

An assembly's actuated joints outside the end-effector module are the arm's
(:func:`arm_joint_mask`); the tool's joints sit at their *unloaded* value
(:func:`unloaded_tool`: a passive spring slide fully extended at its upper limit, fingers open
at their lower limit, closed at their upper limit). A spring tool (:func:`spring_slide`) that
presses with force ``F`` is compressed by :func:`press_depth` (``(F - preload) / k``; the pen
at 20 N: 10 mm, mid travel). :class:`~flexauto.assembly.arm.ArmModel` builds on these.
"""

from __future__ import annotations

import numpy as np

from flexauto.assembly.assembly import Assembly, JointInfo
from flexauto.errors import ControlError

__all__ = ["arm_joint_mask", "press_depth", "spring_slide", "unloaded_tool"]


def arm_joint_mask(assembly: Assembly) -> np.ndarray:
    """Which model joints belong to the arm (active, not in the end-effector).  # (nq,) bool"""
    return np.array(
        [
            not info.joint.passive and assembly.modules[info.module_index].kind != "eef"
            for info in assembly.joints
        ],
        dtype=bool,
    )


def unloaded_tool(assembly: Assembly, closed: bool = False) -> np.ndarray:
    """Full ``q`` with the tool joints unloaded (the convention of this module: passive
    slides at their upper limit, fingers open at the lower limit or closed at the upper);
    arm entries 0.  # (nq,)"""
    mask = arm_joint_mask(assembly)
    q = np.zeros(len(assembly.joints))
    for i, info in enumerate(assembly.joints):
        j = info.joint
        if j.passive:
            q[i] = j.upper
        elif not mask[i]:
            q[i] = j.upper if closed else j.lower
    return q


def press_depth(assembly: Assembly, force: float, clamp: bool = False) -> float:
    """Compression of the tool's spring slide beyond its unloaded (upper) position for which
    the spring pushes ``force`` [N]: ``(F − k (q_ref − q_upper)) / k`` [m].

    Returns 0 when ``force <= 0`` or the tool has no passive spring slide (a rigid tool).
    With ``clamp`` a force beyond the spring's range gives the nearest end of its travel
    (fully compressed, the tool pushes rigidly) instead of an error.

    Raises:
        ControlError: The force is outside what the spring gives over its travel (and not
            ``clamp``).
    """
    info = spring_slide(assembly)
    if force <= 0 or info is None:
        return 0.0
    j = info.joint
    preload = j.stiffness * (j.spring_ref - j.upper)
    depth = (force - preload) / j.stiffness
    travel = j.upper - j.lower
    if clamp:
        return float(min(max(depth, 0.0), travel))
    if not 0.0 <= depth <= travel:
        raise ControlError(
            f"tool {assembly.modules[-1].name!r}: {force:g} N needs "
            f"{depth * 1e3:.1f} mm of compression; its spring gives "
            f"{preload:g}..{preload + j.stiffness * travel:g} N"
        )
    return float(depth)


def spring_slide(assembly: Assembly) -> JointInfo | None:
    """The tool's passive spring slide (the pen's), or None for a rigid tool."""
    last = len(assembly.modules) - 1
    for info in assembly.joints:
        j = info.joint
        if info.module_index == last and j.passive and j.kind == "prismatic" and j.stiffness > 0:
            return info
    return None
