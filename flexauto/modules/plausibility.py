"""Plausibility of module data: its values (mass, inertia, joint limits, mesh paths) and the
whole module (connectors, body tree, friction), for every module source (MJCF fragments,
timor JSON databases).

Each check raises :class:`~flexauto.errors.ModuleError` whose message starts with ``where``
(file and module), names the field and the bad value, and says what would be accepted.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from flexauto.errors import ModuleError
from flexauto.modules.data import ModuleData

__all__ = [
    "check_inertia",
    "check_joint_limits",
    "check_mass",
    "check_mesh_path",
    "check_module",
    "triangle_violation",
]

_TOL = 1e-12
MAX_OFFSET = 10.0  # a module's frames lie this near its body frames [m] (units check)
MAX_TURN = 4 * np.pi  # a finite revolute limit within 2 turns either way [rad] (units check)
_TIMOR_KEYS = (  # a fragment sidecar's joint field -> a timor modules.json's
    ("range", "limits.positionLower/positionUpper"), ("peak_torque", "limits.peakTorque"),
    ("velocity", "limits.velocity"), ("acceleration", "limits.acceleration"),
)  # fmt: skip


def _check_units(module: ModuleData, where: str) -> None:
    """Refuse poses farther than ``MAX_OFFSET`` from their frame (millimetres?) and finite
    revolute limits beyond ``MAX_TURN`` (degrees?): the file's units are metres and radians."""
    poses = [(f"connector '{c.name}'", c.pose) for c in module.connectors]
    poses += [
        (f"joint '{j.name}'", p) for j in module.joints for p in (j.pose_parent, j.pose_child)
    ]
    poses += [(f"body '{b.name}', geom {k}", g.pose) for b in module.bodies
              for k, g in enumerate(b.geoms)]  # fmt: skip
    if module.tcp is not None:
        poses.append(("tcp", module.tcp[1]))
    for what, pose in poses:
        far = float(np.linalg.norm(pose.translation))
        if far > MAX_OFFSET:
            raise ModuleError(
                f"{where}, {what}: pose translation {np.round(pose.translation, 6).tolist()} "
                f"is {far:.4g} m from its frame; module data are in metres and lie within "
                f"{MAX_OFFSET:g} m (millimetres?)"
            )
    key = dict(_TIMOR_KEYS)["range"] if module.source.suffix == ".json" else "range"
    for j in module.joints:
        limits = (j.lower, j.upper)
        if j.kind == "revolute" and any(np.isfinite(v) and abs(v) > MAX_TURN for v in limits):
            raise ModuleError(
                f"{where}, joint '{j.name}': field '{key}' = [{j.lower!r}, {j.upper!r}] rad is "
                "more than 2 turns either way; revolute limits are in radians (degrees?); "
                "accepted |limit| <= 4 pi"
            )


def check_mass(mass: float, where: str, *, allow_zero: bool = False) -> None:
    """Reject a non-positive (or, with ``allow_zero``, a negative) mass [kg]."""
    if not np.isfinite(mass) or mass < 0 or (mass == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ModuleError(f"{where}: field 'mass' = {mass!r} kg must be {bound}")


def triangle_violation(inertia: npt.ArrayLike) -> tuple[int, float] | None:
    """Index and excess of a principal moment larger than the sum of the other two, or None."""
    moments = np.linalg.eigvalsh(np.asarray(inertia, dtype=float))
    for i in range(3):
        others = moments.sum() - moments[i]
        if moments[i] > others + _TOL * max(1.0, moments.max()):
            return i, float(moments[i] - others)
    return None


def check_inertia(inertia: npt.ArrayLike, where: str, *, allow_zero: bool = False) -> None:
    """Reject an inertia tensor [kg m^2] that is not symmetric positive definite or violates
    the triangle inequality of principal moments (``I1 + I2 >= I3``).

    ``allow_zero`` accepts an all-zero tensor (a massless, frame-only body).
    """
    J = np.asarray(inertia, dtype=float)
    shown = np.array2string(J, precision=6, separator=",").replace("\n", "")
    if J.shape != (3, 3) or not np.all(np.isfinite(J)):
        raise ModuleError(f"{where}: field 'inertia' = {shown} must be a finite 3x3 matrix")
    if allow_zero and not np.any(J):
        return
    if not np.allclose(J, J.T, atol=1e-12, rtol=1e-9):
        raise ModuleError(f"{where}: field 'inertia' = {shown} is not symmetric")
    moments = np.linalg.eigvalsh(J)
    if moments.min() <= 0:
        raise ModuleError(
            f"{where}: field 'inertia' = {shown} is not positive definite "
            f"(principal moments {np.round(moments, 9).tolist()}); every moment must be > 0"
        )
    bad = triangle_violation(J)
    if bad is not None:
        i, excess = bad
        raise ModuleError(
            f"{where}: field 'inertia' = {shown} violates the triangle inequality: principal "
            f"moment {moments[i]:.6g} exceeds the sum of the other two by {excess:.3g} kg m^2 "
            "(accepted: I1 + I2 >= I3 for every ordering; use --repair-inertia to fix it)"
        )


def check_joint_limits(
    lower: float,
    upper: float,
    peak_torque: float,
    velocity: float,
    where: str,
    *,
    passive: bool,
    acceleration: float = float("inf"),
    timor: bool = False,
) -> None:
    """Reject an inverted range and, for actuated joints, non-positive torque / velocity /
    acceleration (a drive that cannot accelerate makes every time scaling infeasible).

    ``timor``: name the fields as a timor ``modules.json`` spells them
    (``limits.positionLower`` ...), else as a fragment's sidecar does (``range`` ...).
    """
    key = dict(_TIMOR_KEYS) if timor else {k: k for k, _ in _TIMOR_KEYS}
    # NaN fails every comparison below; +-inf drive limits mean "no limit" (timor databases
    # use them). Position limits must be finite: the IK samples its seeds between them, the
    # run's limit margin and the CAN drives' position range are fractions of them.
    if not (np.isfinite(lower) and np.isfinite(upper)) and lower < upper:
        raise ModuleError(
            f"{where}: field '{key['range']}' = [{lower!r}, {upper!r}]: a joint without position "
            "limits (continuous) is not supported; accepted: finite lower < upper [rad] or [m]"
        )
    if not lower < upper:
        raise ModuleError(
            f"{where}: field '{key['range']}' = [{lower!r}, {upper!r}] is inverted or empty; "
            "lower must be < upper"
        )
    if not passive and not peak_torque > 0:
        raise ModuleError(
            f"{where}: field '{key['peak_torque']}' = {peak_torque!r} must be > 0 for an "
            "actuated joint"
        )
    if not passive and not velocity > 0:
        raise ModuleError(
            f"{where}: field '{key['velocity']}' = {velocity!r} must be > 0 for an actuated joint"
        )
    if not passive and not acceleration > 0:
        raise ModuleError(
            f"{where}: field '{key['acceleration']}' = {acceleration!r} must be > 0 for an "
            "actuated joint (inf: no limit)"
        )
    for name, value in (("peak_torque", peak_torque), ("velocity", velocity),
                        ("acceleration", acceleration)):  # fmt: skip
        if not value >= 0:  # a passive joint may have none (0), never a negative one or NaN
            raise ModuleError(f"{where}: field '{key[name]}' = {value!r} must be >= 0")


def check_mesh_path(path: Path, root: Path, where: str) -> Path:
    """Resolve a mesh path and reject one that leaves ``root`` or does not exist."""
    # '..' may not climb out, and neither may a symbolic link (its target must lie inside).
    resolved = Path(os.path.abspath(path))
    root = Path(os.path.abspath(root))
    if not resolved.is_relative_to(root):
        raise ModuleError(
            f"{where}: mesh file '{path}' leaves the library folder '{root}'; "
            "mesh paths must stay inside it"
        )
    if not resolved.is_file():
        raise ModuleError(f"{where}: mesh file '{path}' does not exist")
    real = resolved.resolve()
    if not real.is_relative_to(root.resolve()):  # a symbolic link pointing out of the folder
        raise ModuleError(
            f"{where}: mesh file '{path}' is a link to '{real}' outside the library folder "
            f"'{root}'; mesh files must stay inside it"
        )
    return resolved


_REQUIRED = {
    "base": ("distal",),
    "joint": ("proximal", "distal"),
    "link": ("proximal", "distal"),
    "eef": ("proximal",),
}


def check_module(module: ModuleData, *, allow_massless_bodies: bool = False) -> None:
    """Raise :class:`ModuleError` naming the file, module and field of the first defect.

    Args:
        module: The module to check.
        allow_massless_bodies: Accept bodies (and modules) with zero mass and zero inertia
            (timor databases use them as frames, e.g. a frame-only end-effector).
    """
    where = f"{module.source}: module '{module.label}'"
    if "," in module.name or module.name != module.name.strip() or not module.name:
        raise ModuleError(  # an assembly string 'a,b,c' could not name it (nor re-read it)
            f"{where}: module ID {module.name!r} is not usable in an assembly string, whose "
            "modules are separated by commas; accepted: an ID without ',' and without "
            "leading or trailing spaces"
        )
    for name in _REQUIRED[module.kind]:
        if module.connector(name) is None:
            raise ModuleError(
                f"{where}: connector site '{name}' is missing "
                f"(a {module.kind} module needs {', '.join(_REQUIRED[module.kind])})"
            )
    if module.kind == "eef" and module.tcp is None:
        raise ModuleError(f"{where}: site 'tcp' is missing (an end-effector needs one)")
    _check_units(module, where)
    names = [b.name for b in module.bodies]
    if len(set(names)) != len(names):
        raise ModuleError(f"{where}: body names repeat: {names}")
    jnames = [j.name for j in module.joints]
    if len(set(jnames)) != len(jnames):  # MuJoCo: "repeated name ... in joint"
        raise ModuleError(f"{where}: joint names repeat: {jnames}")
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
            acceleration=joint.acceleration,
            timor=module.source.suffix == ".json",
        )
        if not joint.gear_ratio > 0:  # timor's gearRatio w_in / w_out: 0 is no drive
            key = "gearRatio" if module.source.suffix == ".json" else "gear_ratio"
            raise ModuleError(
                f"{jwhere}: field '{key}' = {joint.gear_ratio!r}; accepted: a gear ratio > 0 "
                "(motor speed / joint speed; 1 for a direct drive)"
            )
        if min(joint.friction_coulomb, joint.friction_viscous, joint.motor_inertia) < 0:
            raise ModuleError(
                f"{jwhere}: friction and rotor inertia must be >= 0 (coulomb "
                f"{joint.friction_coulomb}, viscous {joint.friction_viscous}, "
                f"rotor {joint.motor_inertia})"
            )
    children = [j.child for j in module.joints]
    if len(module.bodies) != len(module.joints) + 1:  # a body no joint holds floats free
        raise ModuleError(
            f"{where}: {len(module.bodies)} bodies and {len(module.joints)} joints; every "
            f"body but the root '{module.root.name}' hangs on one joint"
        )
    if len(set(children)) != len(children) or module.root.name in children:
        raise ModuleError(f"{where}: the bodies do not form a tree rooted at '{module.root.name}'")
