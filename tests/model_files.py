"""Checks of written model files: ``robot.xml`` portable (dm_control, MuJoCo) and exact.

``assert_portable_mjcf(path)`` parses the file with dm_control's ``mjcf.from_path`` and with
MuJoCo; ``assert_exact_mjcf(path, assembly)`` compares the compiled file with the in-memory
model of the assembly and with the module data, to ``REL`` relative.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import BOUND_MASS, build_mjmodel

REL = 1e-12  # relative tolerance: written file vs in-memory model vs module data

# compiled fields that the file must reproduce (everything the file's numbers decide)
FIELDS = (
    "body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "body_iquat",
    "jnt_pos", "jnt_axis", "jnt_range", "jnt_stiffness", "jnt_actfrcrange", "qpos_spring",
    "dof_armature", "dof_damping", "dof_frictionloss",
    "geom_pos", "geom_quat", "geom_size", "geom_friction", "geom_solref",
    "site_pos", "site_quat", "actuator_ctrlrange",
)  # fmt: skip


def assert_portable_mjcf(path: Path | str) -> mujoco.MjModel:
    """``path`` parses with dm_control's ``mjcf.from_path`` and compiles with MuJoCo."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # dm_control's GLFW import warns without a display
        from dm_control import mjcf

        root = mjcf.from_path(str(path))
    assert root.worldbody is not None
    assert "<frame" not in Path(path).read_text(encoding="utf-8")
    return mujoco.MjModel.from_xml_path(str(path))


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest ``|a - b| / max(|a|, |b|)`` (0 where both are 0)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.maximum(np.abs(a), np.abs(b))
    err = np.abs(a - b) / np.where(scale > 0, scale, 1.0)
    return float(err.max()) if err.size else 0.0


def assert_exact_mjcf(path: Path | str, assembly: Assembly) -> None:
    """The compiled ``path`` equals ``build_mjmodel(assembly)`` and the module data to REL."""
    written = assert_portable_mjcf(path)
    memory = build_mjmodel(assembly)
    for field in FIELDS:
        a, b = getattr(written, field), getattr(memory, field)
        assert a.shape == b.shape, field
        # quaternions and poses built by composition may differ in the last bit (1e-16 abs)
        assert relative_error(a, b) <= REL or np.abs(a - b).max() <= 1e-15, field
    for k, module in enumerate(assembly.modules):
        for body in module.bodies:
            i = mujoco.mj_name2id(written, mujoco.mjtObj.mjOBJ_BODY, assembly.prefix(k) + body.name)
            assert i >= 0, body.name
            inertial = body.inertial
            if inertial.mass == 0 and written.body_mass[i] > 0:  # a bounded massless body
                assert written.body_mass[i] == BOUND_MASS, body.name
                continue
            assert relative_error(written.body_mass[i], inertial.mass) <= REL
            if inertial.mass > 0:
                R = np.empty(9)
                mujoco.mju_quat2Mat(R, written.body_iquat[i])
                R = R.reshape(3, 3)
                tensor = R @ np.diag(written.body_inertia[i]) @ R.T
                scale = np.abs(inertial.inertia).max()
                assert np.abs(tensor - inertial.inertia).max() <= REL * scale, body.name
                assert relative_error(written.body_ipos[i], inertial.com) <= REL or (
                    np.abs(written.body_ipos[i] - inertial.com).max() <= 1e-15
                )
