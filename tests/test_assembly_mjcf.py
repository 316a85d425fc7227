"""The MJCF assembler: actuators, exclusions, scenes."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import build_mjmodel, compile_spec, place_in_scene
from flexauto.errors import ModelError
from flexauto.geometry import SE3, rot_z
from flexauto.modules.library import ModuleLibrary

PAPER = "base,pb145,link350,pb145,link350,pb115,pen"
SCENE = """<mujoco><compiler angle="{angle}"/>
<worldbody><geom name="floor" type="plane" size="2 2 0.1"/>
<body name="wall" pos="0.9 0 0.5"><geom name="wall" type="box" size="0.02 0.5 0.5"/></body>
</worldbody></mujoco>"""


def test_actuators_limits_and_friction(library: ModuleLibrary) -> None:
    model = build_mjmodel(Assembly.from_string(PAPER, library))
    assert model.nu == 6  # the pen's slide is passive
    assert np.allclose(model.actuator_ctrlrange[:4, 1], 75.504)
    assert np.allclose(model.actuator_ctrlrange[4:, 1], 40.0)
    assert np.allclose(model.dof_armature[:2], 5.23e-5 * 160**2)
    assert np.allclose(model.dof_frictionloss[:2], [7.14, 5.1])
    assert np.allclose(model.dof_damping[:2], [15.68, 13.91])
    assert model.opt.timestep == pytest.approx(0.0005)


def test_no_contacts_by_construction(library: ModuleLibrary) -> None:
    """At q = 0 and across random configurations no adjacent or same-module pair collides."""
    model = build_mjmodel(Assembly.from_string(PAPER, library))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    module_of = {i: model.body(i).name.split("_")[0] for i in range(model.nbody)}
    rng = np.random.default_rng(3)
    for _ in range(50):
        data.qpos[:] = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        mujoco.mj_forward(model, data)
        for c in data.contact[: data.ncon]:
            a, b = (int(module_of[model.geom_bodyid[g]][1:]) for g in (c.geom1, c.geom2))
            assert abs(a - b) >= 2  # only non-adjacent modules may touch


def test_robot_in_scene(library: ModuleLibrary, tmp_path: Path) -> None:
    scene = tmp_path / "scene.xml"
    scene.write_text(SCENE.format(angle="radian"))
    assembly = Assembly.from_string(PAPER, library)
    base = SE3(rot_z(0.5), [0.1, 0.2, 0.3])
    model = compile_spec(place_in_scene(assembly, scene, base), "test")
    alone = build_mjmodel(assembly)
    assert model.nq == alone.nq and model.nu == alone.nu
    assert np.allclose(model.jnt_range, alone.jnt_range)
    d1, d2 = mujoco.MjData(model), mujoco.MjData(alone)
    q = np.linspace(-0.3, 0.4, model.nq)
    d1.qpos[:], d2.qpos[:] = q, q
    mujoco.mj_kinematics(model, d1)
    mujoco.mj_kinematics(alone, d2)
    assert np.allclose(d1.site("tcp").xpos, base.apply(d2.site("tcp").xpos), atol=1e-12)
    assert model.body("wall").id > 0


def test_degree_scene_is_refused(library: ModuleLibrary, tmp_path: Path) -> None:
    scene = tmp_path / "scene.xml"
    scene.write_text(SCENE.format(angle="degree"))
    with pytest.raises(ModelError, match="degrees"):
        place_in_scene(Assembly.from_string(PAPER, library), scene)


def test_unreadable_scene(library: ModuleLibrary, tmp_path: Path) -> None:
    scene = tmp_path / "scene.xml"
    scene.write_text("<mujoco><worldbody><geom type='nope'/></worldbody></mujoco>")
    with pytest.raises(ModelError, match=r"scene\.xml"):
        place_in_scene(Assembly.from_string(PAPER, library), scene)
