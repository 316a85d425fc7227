"""Structural and physical validation of :class:`~flexauto.modules.data.ModuleData`."""

from __future__ import annotations

from flexauto.errors import ModuleError
from flexauto.modules.checks import check_inertia, check_joint_limits, check_mass
from flexauto.modules.data import ModuleData

__all__ = ["validate_module"]

_REQUIRED = {
    "base": ("distal",),
    "joint": ("proximal", "distal"),
    "link": ("proximal", "distal"),
    "eef": ("proximal",),
}


def validate_module(module: ModuleData, *, allow_massless_bodies: bool = False) -> None:
    """Raise :class:`ModuleError` naming the file, module and field of the first defect.

    Args:
        module: The module to check.
        allow_massless_bodies: Accept bodies (and modules) with zero mass and zero inertia
            (timor databases use them as frames, e.g. a frame-only end-effector).
    """
    where = f"{module.source}: module '{module.label}'"
    for name in _REQUIRED[module.kind]:
        if module.connector(name) is None:
            raise ModuleError(
                f"{where}: connector site '{name}' is missing "
                f"(a {module.kind} module needs {', '.join(_REQUIRED[module.kind])})"
            )
    if module.kind == "eef" and module.tcp is None:
        raise ModuleError(f"{where}: site 'tcp' is missing (an end-effector needs one)")
    names = [b.name for b in module.bodies]
    if len(set(names)) != len(names):
        raise ModuleError(f"{where}: body names repeat: {names}")
    for body in module.bodies:
        bwhere = f"{where}, body '{body.name}'"
        check_mass(body.inertial.mass, bwhere, allow_zero=allow_massless_bodies)
        check_inertia(body.inertial.inertia, bwhere, allow_zero=body.inertial.mass == 0)
    if module.kind != "base" and module.mass <= 0 and not allow_massless_bodies:
        raise ModuleError(f"{where}: field 'mass' = {module.mass} kg in total must be > 0")
    for joint in module.joints:
        jwhere = f"{where}, joint '{joint.name}'"
        for end in (joint.parent, joint.child):
            if end not in names:
                raise ModuleError(f"{jwhere}: body {end!r} does not exist; bodies: {names}")
        check_joint_limits(
            joint.lower,
            joint.upper,
            joint.peak_torque,
            joint.velocity,
            jwhere,
            passive=joint.passive,
        )
        if joint.gear_ratio <= 0:
            raise ModuleError(f"{jwhere}: field 'gear_ratio' = {joint.gear_ratio} must be > 0")
        if min(joint.friction_coulomb, joint.friction_viscous, joint.motor_inertia) < 0:
            raise ModuleError(
                f"{jwhere}: friction and rotor inertia must be >= 0 (coulomb "
                f"{joint.friction_coulomb}, viscous {joint.friction_viscous}, "
                f"rotor {joint.motor_inertia})"
            )
    children = [j.child for j in module.joints]
    if len(set(children)) != len(children) or module.root.name in children:
        raise ModuleError(f"{where}: the bodies do not form a tree rooted at '{module.root.name}'")
