"""Written model files are portable (dm_control, MuJoCo) and exact (1e-12 relative)."""

from __future__ import annotations

import random
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from model_files import REL, assert_exact_mjcf, assert_portable_mjcf, relative_error

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.enumerate import iter_assemblies
from flexauto.assembly.export import write_robot_dir
from flexauto.assembly.mjcf import BOUND_MASS, assembly_spec, build_mjmodel
from flexauto.assembly.mjcf_xml import format_numbers, portable_xml
from flexauto.assembly.pinocchio_model import build_pinocchio
from flexauto.errors import ModelError
from flexauto.geometry import SE3, rot_x, rot_z
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet

IMPROV = "1,21,14,22,6,23,15,101"


def _random_sequences(library: ModuleLibrary, n: int) -> list[str]:
    names = []
    for ee in ("pen", "gripper"):
        names += [
            ",".join(a) for a in iter_assemblies(ModuleSet.load("lwa4p_paper", library, ee=ee))
        ]
    return random.Random(11).sample(names, n)


@pytest.mark.parametrize("index", range(4))
def test_random_assembly_robot_xml_is_portable_and_exact(
    library: ModuleLibrary, tmp_path: Path, index: int
) -> None:
    assembly = Assembly.from_string(_random_sequences(library, 4)[index], library)
    files = write_robot_dir(assembly, library, tmp_path)
    assert_exact_mjcf(files["mjcf"], assembly)


def test_improv_robot_xml_is_portable_and_exact(improv: ModuleLibrary, tmp_path: Path) -> None:
    assembly = Assembly.from_string(IMPROV, improv)
    files = write_robot_dir(assembly, improv, tmp_path)
    assert_exact_mjcf(files["mjcf"], assembly)
    # MuJoCo's own writer rounds these inertias (about 6 significant digits); ours does not
    rounded = ET.fromstring(assembly_spec(assembly).to_xml())
    exact = ET.fromstring(files["mjcf"].read_text(encoding="utf-8"))

    def inertias(root: ET.Element) -> np.ndarray:
        return np.array([[float(v) for v in e.get("diaginertia", "0 0 0").split()]
                         for e in root.iter("inertial")])  # fmt: skip

    memory = build_mjmodel(assembly).body_inertia[1:]
    assert relative_error(inertias(rounded), memory) > 1e-8
    assert relative_error(inertias(exact), memory) <= REL


def test_posed_robot_frames_are_flattened_exactly(library: ModuleLibrary, tmp_path: Path) -> None:
    assembly = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen", library)
    pose = SE3(rot_z(0.3) @ rot_x(-0.7), [0.123456789012, -0.2, 0.3])
    spec = assembly_spec(assembly, pose)
    assert "<frame" in spec.to_xml()  # what the flattening removes
    path = tmp_path / "posed.xml"
    path.write_text(portable_xml(spec, "posed"), encoding="utf-8")
    written = assert_portable_mjcf(path)
    memory = build_mjmodel(assembly, pose)
    for field in ("body_pos", "body_quat", "site_pos", "site_quat", "jnt_axis", "geom_pos"):
        a, b = getattr(written, field), getattr(memory, field)
        assert np.abs(a - b).max() <= 1e-15 + REL * np.abs(b).max(), field
    data_w, data_m = mujoco.MjData(written), mujoco.MjData(memory)
    q = np.random.default_rng(0).uniform(-1, 1, written.nq)
    data_w.qpos[:], data_m.qpos[:] = q, q
    mujoco.mj_kinematics(written, data_w)
    mujoco.mj_kinematics(memory, data_m)
    np.testing.assert_allclose(data_w.site_xpos, data_m.site_xpos, rtol=0, atol=1e-14)


def test_urdf_stays_exact(improv: ModuleLibrary, tmp_path: Path) -> None:
    assembly = Assembly.from_string(IMPROV, improv)
    files = write_robot_dir(assembly, improv, tmp_path)
    robot = build_pinocchio(assembly)
    urdf = pin.buildModelFromUrdf(str(files["urdf"]))
    assert [urdf.names[i] for i in range(1, urdf.njoints)] == [
        robot.model.names[i] for i in range(1, robot.model.njoints)
    ]
    for i in range(1, urdf.njoints):
        a, b = urdf.inertias[i], robot.model.inertias[i]
        assert relative_error(a.mass, b.mass) <= REL
        assert np.abs(a.inertia - b.inertia).max() <= REL * np.abs(b.inertia).max()
        assert np.abs(a.lever - b.lever).max() <= 1e-15 + REL * np.abs(b.lever).max()


def test_numbers_read_back_exactly() -> None:
    values = [0.39584067, 1 / 3, -0.0, 2.0, 1e-300, -7.123456789012345e5]
    text = format_numbers(values)
    assert [float(v) for v in text.split()] == [v + 0.0 for v in values]
    assert text.split()[2:4] == ["0", "2"]
    assert format_numbers([np.float32(0.28)], single=True) == "0.28"


def test_unnamed_element_in_a_frame_is_refused() -> None:
    spec = mujoco.MjSpec()
    frame = spec.worldbody.add_frame()
    frame.pos = [0.0, 0.0, 0.1]
    body = spec.worldbody.add_body()
    body.set_frame(frame)
    body.add_geom().size = [0.1, 0, 0]
    with pytest.raises(ModelError, match=r"unnamed <body> sits in a <frame>"):
        portable_xml(spec, "test spec")


def test_unwritable_spec_is_a_model_error() -> None:
    spec = mujoco.MjSpec()
    spec.worldbody.add_body().add_geom().meshname = "missing"
    with pytest.raises(ModelError, match=r"bad spec: MuJoCo cannot write the model"):
        portable_xml(spec, "bad spec")


@pytest.mark.parametrize("scene", ["door", "pick_place"])
def test_shipped_scene_files_are_portable(repo_root: Path, scene: str) -> None:
    model = assert_portable_mjcf(repo_root / "scenes" / scene / "scene.xml")
    assert model.nbody > 1


def test_massless_moving_bodies_get_the_documented_bound(
    improv: ModuleLibrary, tmp_path: Path
) -> None:
    # PB21 then PB22: the massless output body of the first carries only the massless input
    # body of the second, which MuJoCo refuses as it is (mjMINVAL)
    assembly = Assembly.from_string("1,21,22,14,23,15,101", improv)
    model = build_mjmodel(assembly)
    bounded = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i)
        for i in range(model.nbody)
        if model.body_mass[i] == BOUND_MASS
    ]
    assert bounded == ["m1_21_body_3"]
    assert model.body_mass.sum() == pytest.approx(assembly.mass + BOUND_MASS, abs=1e-12)
    files = write_robot_dir(assembly, improv, tmp_path)
    assert_exact_mjcf(files["mjcf"], assembly)
