"""Our reading of the MJCF fragments agrees with MuJoCo's own compiler."""

from __future__ import annotations

import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexauto.assembly.mjcf import module_spec
from flexauto.errors import ModuleError
from flexauto.modules.library import ModuleLibrary

MODULES = ["base", "pb145", "pb115", "link350", "pen", "gripper"]


def _root_frame(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    return data.xmat[1].reshape(3, 3), data.xpos[1]


def _summary(model: mujoco.MjModel) -> dict[str, object]:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    R0, p0 = _root_frame(model, data)
    sites = {
        model.site(i).name.split("_")[-1]
        if model.site(i).name.endswith(("proximal", "distal", "tcp"))
        else model.site(i).name: R0.T @ (data.site_xpos[i] - p0)
        for i in range(model.nsite)
    }
    return {
        "mass": {model.body(i).name: model.body_mass[i] for i in range(1, model.nbody)},
        "moments": {
            model.body(i).name: np.sort(model.body_inertia[i]) for i in range(1, model.nbody)
        },
        "range": {model.joint(i).name: model.jnt_range[i] for i in range(model.njnt)},
        "armature": {model.joint(i).name: model.dof_armature[i] for i in range(model.njnt)},
        "damping": {model.joint(i).name: model.dof_damping[i] for i in range(model.njnt)},
        "frictionloss": {model.joint(i).name: model.dof_frictionloss[i] for i in range(model.njnt)},
        "geom_friction": {i: model.geom_friction[i] for i in range(model.ngeom)},
        "geom_solref": {i: model.geom_solref[i] for i in range(model.ngeom)},
        "geom_solimp": {i: model.geom_solimp[i] for i in range(model.ngeom)},
        "geom_priority": {i: model.geom_priority[i] for i in range(model.ngeom)},
        "sites": sites,
    }


@pytest.mark.parametrize("name", MODULES)
def test_fragment_reading_matches_mujoco(
    library: ModuleLibrary, repo_root: Path, name: str
) -> None:
    reference = mujoco.MjModel.from_xml_path(str(repo_root / "modules_xml" / f"{name}.xml"))
    ours = module_spec(library[name]).compile()
    ref, got = _summary(reference), _summary(ours)
    for key in ("mass", "moments", "range", "armature", "damping", "frictionloss",
                "geom_friction", "geom_solref", "geom_solimp", "geom_priority"):  # fmt: skip
        assert ref[key].keys() == got[key].keys(), key  # type: ignore[attr-defined]
        for k in ref[key]:  # type: ignore[attr-defined]
            assert np.allclose(ref[key][k], got[key][k], atol=1e-12), (key, k)  # type: ignore[index]
    for site, pos in ref["sites"].items():  # type: ignore[attr-defined]
        assert np.allclose(pos, got["sites"][site], atol=1e-12), site  # type: ignore[index]


def test_paper_module_data(library: ModuleLibrary) -> None:
    pb145, pb115, link = library["pb145"], library["pb115"], library["link350"]
    assert pb145.mass == pytest.approx(3.9) and pb115.mass == pytest.approx(1.8)
    j = pb145.joints[0]
    assert (j.upper, j.peak_torque, j.velocity, j.acceleration) == (2.9671, 75.504, 1.2566, 2.618)
    assert j.gear_ratio == 160 and j.motor_inertia == pytest.approx(5.23e-5)
    assert (j.friction_coulomb, j.friction_viscous) == (7.14, 15.68)
    assert pb115.joints[0].peak_torque == 40.0 and pb115.joints[0].gear_ratio == 100
    assert link.mass == pytest.approx(1.62)
    distal = link.connector("distal")
    assert distal is not None and np.allclose(distal.pose.translation, [0, -0.35, 0])


def test_pen_spring_is_20_newton_at_mid_travel(library: ModuleLibrary) -> None:
    slide = library["pen"].joints[0]
    mid = 0.5 * (slide.lower + slide.upper)
    assert slide.passive and slide.kind == "prismatic"
    assert -slide.stiffness * (mid - slide.spring_ref) == pytest.approx(20.0)


def test_alternative_orientations_match_mujoco(repo_root: Path, tmp_path: Path) -> None:
    """Degrees, euler with a custom sequence, axisangle, xyaxes and zaxis read as MuJoCo does."""
    lib = tmp_path / "lib"
    shutil.copytree(repo_root / "modules_xml", lib)
    pen = lib / "pen.xml"
    text = pen.read_text()
    for old, new in (
        ('<compiler angle="radian"/>', '<compiler angle="degree" eulerseq="zyX"/>'),
        ('<body name="tip" pos="0 0 0.12">', '<body name="tip" pos="0 0 0.12" euler="10 20 30">'),
        (
            '<site name="tcp" pos="0 0 0.02"/>',
            '<site name="tcp" pos="0 0 0.02" axisangle="1 1 0 40"/>',
        ),
        (
            '<inertial pos="0 0 0.05" mass="0.35"',
            '<inertial pos="0 0 0.05" xyaxes="0 1 0 -1 0 0" mass="0.35"',
        ),
        ('size="0.02 0.06" pos="0 0 0.06"', 'size="0.02 0.06" pos="0 0 0.06" zaxis="0 1 1"'),
        (
            'size="0.008 0.012" pos="0 0 0.0"',
            'size="0.008 0.012" pos="0 0 0.0" friction="0.8" solref="0.005 1"',
        ),
    ):
        assert old in text, old
        text = text.replace(old, new)
    pen.write_text(text)
    reference = mujoco.MjModel.from_xml_path(str(pen))
    ours = module_spec(ModuleLibrary.from_folder(lib)["pen"]).compile()
    for model in (reference, ours):
        model.opt.gravity[:] = 0
    d_ref, d_ours = mujoco.MjData(reference), mujoco.MjData(ours)
    mujoco.mj_kinematics(reference, d_ref)
    mujoco.mj_kinematics(ours, d_ours)

    def relative(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
        R0, p0 = data.xmat[1].reshape(3, 3), data.xpos[1]
        i = model.site(name).id
        T = np.eye(4)
        T[:3, :3] = R0.T @ data.site_xmat[i].reshape(3, 3)
        T[:3, 3] = R0.T @ (data.site_xpos[i] - p0)
        return T

    for name in ("tcp", "proximal"):
        assert np.allclose(
            relative(reference, d_ref, name), relative(ours, d_ours, name), atol=1e-12
        )
    assert np.allclose(
        np.sort(reference.body_inertia[1]), np.sort(ours.body_inertia[1]), atol=1e-12
    )
    geom_ref = [reference.geom(i) for i in range(reference.ngeom) if reference.geom(i).contype[0]]
    geom_ours = [ours.geom(i) for i in range(ours.ngeom) if ours.geom(i).contype[0]]
    assert np.allclose(geom_ref[0].quat, geom_ours[0].quat, atol=1e-12) or np.allclose(
        geom_ref[0].quat, -geom_ours[0].quat, atol=1e-12
    )


@pytest.mark.parametrize(
    ("old", "new", "said"),
    [
        # each typo was silently ignored (exit 0), or named as a missing field
        ("[identity]", 'colour = "red"\n[identity]',
         "pb115.toml: unknown key 'colour'; accepted keys: kind, description, identity, joints"),
        ("type_id = 23", "type_ID = 23", "pb115.toml: [identity]: unknown key 'type_ID'"),
        ("acceleration = 2.618     #", "acceleraton = 2.618     #",
         "pb115.toml: [joints.j1]: unknown key 'acceleraton'; accepted keys: velocity, accel"),
        ("[connectors.distal]", "[connectors.dstal]", "[connectors]: unknown key 'dstal'"),
        ("[joints.j2]\n", "[joints.j3]\nvelocity = 1.0\nacceleration = 1.0\n[joints.j2]\n",
         "pb115.toml: [joints]: unknown key 'j3'; accepted keys: j1, j2"),
        # a renamed table: was "joint 'j2': field 'velocity' is missing", naming no j3
        ("[joints.j2]\n", "[joints.j3]\n", "pb115.toml: [joints]: unknown key 'j3'; accepted"),
    ],
)  # fmt: skip
def test_sidecar_keys_are_checked(repo_root: Path, tmp_path: Path, old: str, new: str, said: str):
    lib = tmp_path / "lib"
    shutil.copytree(repo_root / "modules_xml", lib)
    sidecar = lib / "pb115.toml"
    assert old in sidecar.read_text()
    sidecar.write_text(sidecar.read_text().replace(old, new, 1))
    with pytest.raises(ModuleError) as err:
        ModuleLibrary.from_folder(lib)
    assert said in str(err.value), err.value
