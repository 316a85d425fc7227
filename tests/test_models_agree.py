"""The MuJoCo model, the pinocchio model, the D-H table and the URDF describe one robot."""

from __future__ import annotations

import random

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.dh import dh_table
from flexauto.assembly.enumerate import iter_assemblies
from flexauto.assembly.mjcf import build_mjmodel
from flexauto.assembly.pinocchio_model import RobotModel, build_pinocchio
from flexauto.assembly.urdf import urdf_string
from flexauto.modules.library import ModuleLibrary
from flexauto.modules.sets import ModuleSet

IMPROV = "1,21,14,22,6,23,15,101"


def _random_assemblies(library: ModuleLibrary, n: int = 24) -> list[str]:
    names = []
    for ee in ("pen", "gripper"):
        names += [
            ",".join(a) for a in iter_assemblies(ModuleSet.load("lwa4p_paper", library, ee=ee))
        ]
    return random.Random(7).sample(names, n)


def _frictionless(model: mujoco.MjModel) -> mujoco.MjModel:
    model.dof_damping[:] = 0
    model.dof_frictionloss[:] = 0
    model.jnt_stiffness[:] = 0
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    return model


def _check_agreement(assembly: Assembly, robot: RobotModel, configs: int, seed: int) -> None:
    model = _frictionless(build_mjmodel(assembly))
    data = mujoco.MjData(model)
    pdata = robot.data()
    table = dh_table(robot)
    urdf_model = (
        pin.buildModelFromUrdf_string(urdf_string(robot))
        if hasattr(pin, "buildModelFromUrdf_string")
        else pin.buildModelFromXML(urdf_string(robot))
    )
    urdf_data = urdf_model.createData()
    urdf_tcp = urdf_model.getFrameId("tcp")
    assert [urdf_model.names[i] for i in range(1, urdf_model.njoints)] == [
        j.name for j in assembly.joints
    ]
    assert [model.joint(i).name for i in range(model.njnt)] == [j.name for j in assembly.joints]
    rng = np.random.default_rng(seed)
    for _ in range(configs):
        q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        v = rng.normal(size=model.nv)
        a = rng.normal(size=model.nv)
        data.qpos[:] = q
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        site_R = data.site("tcp").xmat.reshape(3, 3)
        site_p = data.site("tcp").xpos
        poses = {
            "pinocchio": robot.tcp_pose(q, pdata),
            "dh": table.forward(q),
        }
        pin.framesForwardKinematics(urdf_model, urdf_data, q)
        U = urdf_data.oMf[urdf_tcp]
        for name, T in poses.items():
            assert np.abs(T.translation - site_p).max() < 1e-9, name
            assert np.abs(T.rotation - site_R).max() < 1e-9, name
        assert np.abs(U.translation - site_p).max() < 1e-9
        assert np.abs(U.rotation - site_R).max() < 1e-9
        # Mass matrix and gravity.
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        Mp = pin.crba(robot.model, pdata, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        assert np.abs(M - Mp).max() <= 1e-8 * np.abs(M).max()
        g = pin.computeGeneralizedGravity(robot.model, pdata, q)
        # relative, with a 1e-8 N m floor where gravity torques vanish (vertical axes)
        assert np.abs(data.qfrc_bias - g).max() <= 1e-8 * max(np.abs(g).max(), 1.0)
        # Inverse dynamics with velocity and acceleration.
        data.qvel[:] = v
        mujoco.mj_forward(model, data)
        data.qacc[:] = a  # after mj_forward, which overwrites qacc
        mujoco.mj_inverse(model, data)
        tau = pin.rnea(robot.model, pdata, q, v, a)
        assert np.abs(data.qfrc_inverse - tau).max() <= 1e-8 * np.abs(tau).max()


@pytest.mark.parametrize("index", range(24))
def test_random_lwa4p_assemblies_agree(library: ModuleLibrary, index: int) -> None:
    sequence = _random_assemblies(library)[index]
    assembly = Assembly.from_string(sequence, library)
    _check_agreement(assembly, build_pinocchio(assembly), configs=5, seed=index)


def test_improv_assembly_imports_and_agrees(improv: ModuleLibrary) -> None:
    assembly = Assembly.from_string(IMPROV, improv)
    assert assembly.dof == 6
    assert assembly.mass == pytest.approx(12.817, abs=1e-9)
    model = build_mjmodel(assembly)
    assert model.nq == 6
    assert float(model.body_mass.sum()) == pytest.approx(12.817, abs=1e-9)
    _check_agreement(assembly, build_pinocchio(assembly), configs=10, seed=1)


def test_improv_header_names_resolve(improv: ModuleLibrary) -> None:
    by_name = Assembly.from_string("base,PB21,L8,PB22,L4,PB23,L9,L11", improv)
    assert by_name.sequence == IMPROV


def test_base_pose_moves_every_model(library: ModuleLibrary) -> None:
    from flexauto.geometry import SE3, rot_z

    assembly = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen", library)
    base = SE3(rot_z(0.7), [0.2, -0.1, 0.3])
    q = np.linspace(-0.5, 0.6, 7)
    model = build_mjmodel(assembly, base)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    moved = build_pinocchio(assembly, base).tcp_pose(q)
    at_origin = build_pinocchio(assembly).tcp_pose(q)
    assert np.allclose(moved.translation, data.site("tcp").xpos, atol=1e-12)
    assert (base @ at_origin).is_close(moved, 1e-12)
