"""The one arm model: joint split, limits and the tool convention, shared by every stage."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from flexauto.assembly.arm import ArmModel, arm_joint_mask, press_depth
from flexauto.assembly.assembly import Assembly
from flexauto.control.model import ControlModel
from flexauto.errors import ControlError
from flexauto.synthesis.candidate import CandidateArm

PEN = "base,pb145,link350,pb145,link350,pb115,pen"
GRIP = "base,pb145,link350,pb145,link350,pb115,gripper"


@pytest.fixture(scope="module")
def pen() -> ArmModel:
    return ArmModel.from_assembly(Assembly.from_string(PEN))


def test_joint_split_and_limits(pen: ArmModel) -> None:
    assert pen.n == 6 and pen.nq == 7 and pen.passive.tolist() == [6] and pen.grippers.size == 0
    assert pen.names == ("m1_j1", "m1_j2", "m3_j1", "m3_j2", "m5_j1", "m5_j2")
    assert arm_joint_mask(pen.assembly).tolist() == [True] * 6 + [False]
    assert pen.peak_torque[6] == 0.0 and np.all(pen.arm_peak_torque > 0)
    assert np.array_equal(pen.arm_velocity, pen.velocity[:6])
    joints = pen.assembly.joints
    assert pen.arm_lower.tolist() == [joints[i].joint.lower for i in range(6)]


def test_tool_convention_is_decided_once(pen: ArmModel) -> None:
    slide = pen.assembly.joints[6].joint
    # unloaded: the spring slide fully extended; pressing 20 N: 10 mm in = mid travel
    assert pen.q_open[6] == slide.upper == pen.q_tool_nominal[6]
    assert pen.press_depth(20.0) == pytest.approx(0.01)
    assert pen.tool_q(press=20.0)[6] == pytest.approx(0.5 * (slide.lower + slide.upper))
    # synthesis' view uses the same values
    view = CandidateArm.build(pen.assembly, press=20.0)
    assert view.q_open[6] == pytest.approx(pen.tool_q(press=20.0)[6])
    assert CandidateArm.build(pen.assembly).q_open[6] == slide.upper
    # beyond the spring's range the tool bottoms out (rigid push), or the run refuses it
    assert pen.tool_q(press=1e4)[6] == pytest.approx(slide.lower)
    with pytest.raises(ControlError, match="compression"):
        press_depth(pen.assembly, 45.0)


def test_gripper_open_and_closed() -> None:
    g = ArmModel.from_assembly(Assembly.from_string(GRIP))
    assert g.grippers.size == 2 and g.passive.size == 0 and g.press_depth(20.0) == 0.0
    for i in g.grippers:
        j = g.assembly.joints[i].joint
        assert g.q_open[i] == j.lower and g.q_closed[i] == j.upper
    path = g.full_path(np.zeros((3, 6)), closed=[False, True, False])
    assert np.array_equal(path[1], g.q_closed) and np.array_equal(path[2], g.q_open)


def test_full_and_tcp(pen: ArmModel) -> None:
    qa = np.linspace(-0.5, 0.5, 6)
    q = pen.full(qa)
    assert np.array_equal(q[pen.arm], qa) and q[6] == pen.q_open[6]
    assert np.allclose(pen.tcp_pose(qa).as_matrix(), pen.robot.tcp_pose(q).as_matrix())
    assert np.array_equal(pen.full_q(qa), q)


def test_model_error_is_a_copy(pen: ArmModel) -> None:
    heavy = pen.with_model_error(payload_error=0.3, friction_error=0.5, payload_mass=1.0)
    q, z = np.full(7, 0.2), np.zeros(7)
    g0 = pin.rnea(pen.model, pen.model.createData(), q, z, z)
    g1 = pin.rnea(heavy.model, heavy.model.createData(), q, z, z)
    assert np.abs(g1[:6]).sum() > np.abs(g0[:6]).sum()
    assert np.allclose(heavy.robot.coulomb, 1.5 * pen.robot.coulomb)
    assert heavy.payload_error == 0.3 and pen.payload_error == 0.0
    assert ControlModel is ArmModel
    with pytest.raises(ControlError, match="payload_error"):
        pen.with_model_error(payload_error=-1.0)
    with pytest.raises(ControlError, match="payload_mass"):
        pen.with_model_error(payload_mass=-1.0)
