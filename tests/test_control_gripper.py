"""The twin's parallel gripper holds like a real one (issue 10): its fingers stay symmetric about
the tcp under a sideways load (the synchronised :class:`GripperLaw`) and a held cube does not
creep down the grip (the finger pads' contact, ``modules_xml/gripper.xml``).

The hold runs the demo's pick-and-place robot in the shipped scene at a mid-transport posture,
the arm held by gravity compensation + PD, the fingers by the library's law, the cube put
between the open fingers (gravity off while they close)."""

from __future__ import annotations

import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
from reference_law import ReferenceController
from scipy.spatial.transform import Rotation

from flexauto.assembly.assembly import Assembly
from flexauto.backends import MujocoPlant, PlantOptions, SceneSetup, build_world
from flexauto.control import Controller, TaskReference
from flexauto.control.gains import Gains
from flexauto.control.gripper import GripperLaw
from flexauto.control.model import ControlModel
from flexauto.control.reference import load_traj
from flexauto.errors import ModuleError
from flexauto.modules import ModuleLibrary

SEQ = "base,pb145,link350,link350,link350,pb145,link350,pb115,gripper"  # the demo's best
Q_CARRY = [2.3326, -0.3819, 1.1795, -0.0184, 1.5489, 0.8433]  # its arm mid-transport [rad]
PERIOD = 0.002  # [s] the controller's
PP_SEQ = "base,pb145,link350,pb145,link350,pb115,gripper"  # test_control_pick_place's robot
PP_SEED = np.array([1.63729, -0.63425, 0.94322, 0.16218, 1.73412, -0.09517])  # its start plan
FIX = Path(__file__).parent / "fixtures" / "control"


class _Arm:
    """Stand-in for the law's model: the fields :class:`GripperLaw` reads."""

    def __init__(self, lower: list[float], upper: list[float], peak: list[float]) -> None:
        self.grippers = np.arange(len(lower))
        self.lower, self.upper = np.array(lower), np.array(upper)
        self.peak_torque = np.array(peak)


def test_the_law_squeezes_at_the_grip_force_and_centres_the_pair() -> None:
    law = GripperLaw(_Arm([0, 0], [0.025, 0.025], [40, 40]), Gains())  # type: ignore[arg-type]
    # open, at rest: both fingers pushed open by the same PD force (no centring needed)
    np.testing.assert_allclose(law([0.01, 0.01], [0, 0], 0.0), [-20.0, -20.0])
    # squeezing a cube centred: both at the squeeze limit, not beyond it
    np.testing.assert_allclose(law([0.004, 0.004], [0, 0], 1.0), [20.0, 20.0])
    # the pair pushed 1 mm sideways (left closed further, right opened): the squeeze stays
    # 20 N on the mean, the centring adds kp * 1 mm = 4 N against the shift on each finger
    np.testing.assert_allclose(law([0.005, 0.003], [0, 0], 1.0), [16.0, 24.0])
    # a large shift is clipped at each drive's peak force, not at the squeeze limit
    np.testing.assert_allclose(law([0.011, 0.0], [0, 0], 1.0), [20 - 22.0, 40.0])
    # the net force on a shifted pair opposes the shift; the old law gave 20 + 20 (none)
    f = law([0.005, 0.003], [0, 0], 1.0)
    assert f[1] - f[0] == pytest.approx(2 * Gains().grip_kp * 0.001)
    # a differential velocity is damped: k_d times each finger's offset from the mean speed
    np.testing.assert_allclose(law([0.004, 0.004], [0.1, -0.1], 1.0), [16.0, 24.0])


def test_one_finger_keeps_the_plain_force_limited_pd() -> None:
    law = GripperLaw(_Arm([0], [0.025], [40]), Gains())  # type: ignore[arg-type]
    for q, qd, g in [(0.0, 0.0, 1.0), (0.02, 0.0, 0.9), (0.01, 0.3, 0.0), (0.024, -1.0, 1.0)]:
        plain = np.clip(4000.0 * (g * 0.025 - q) - 40.0 * qd, -20.0, 20.0)
        np.testing.assert_allclose(law([q], [qd], g), [plain], rtol=0, atol=1e-12)


def _hold(push_n: float, hold_s: float) -> dict[str, np.ndarray]:
    """Close on the cube, hold it ``hold_s`` [s], then push it ``push_n`` [N] along the finger
    axis for 1 s. Returns the fingers [m] and the cube in the tcp frame [m] per tick."""
    assembly = Assembly.from_string(SEQ)
    model = build_world(assembly, SceneSetup.load("pick_place"))
    data = mujoco.MjData(model)
    control = ControlModel.from_assembly(assembly)
    law = GripperLaw(control, Gains())
    names = [j.name for j in assembly.joints]
    qadr = np.array([model.joint(n).qposadr[0] for n in names])
    vadr = np.array([model.joint(n).dofadr[0] for n in names])
    act = np.array([model.actuator(n).id for n in names])
    arm, fingers = control.arm, control.grippers
    data.qpos[qadr[arm]] = Q_CARRY
    mujoco.mj_forward(model, data)
    tcp = data.site("tcp")
    rot = tcp.xmat.reshape(3, 3)
    cube = model.body("object")
    free = model.jnt_qposadr[cube.jntadr[0]]
    data.qpos[free : free + 3] = tcp.xpos + rot @ [0, 0, 0.0045]  # as the demo grasps it
    data.qpos[free + 3 : free + 7] = Rotation.from_matrix(rot).as_quat(scalar_first=True)
    mujoco.mj_forward(model, data)
    gravity = model.opt.gravity.copy()
    model.opt.gravity[:] = 0.0
    steps = round(PERIOD / model.opt.timestep)
    ticks = round((0.5 + hold_s + 1.0) / PERIOD)
    out = {"fingers": np.zeros((ticks, 2)), "cube": np.zeros((ticks, 3)), "t": np.zeros(ticks)}
    for k in range(ticks):
        t = k * PERIOD
        if t >= 0.3:
            model.opt.gravity[:] = gravity
        q, qd = data.qpos[qadr], data.qvel[vadr]
        tau = np.zeros(len(names))
        tau[arm] = data.qfrc_bias[vadr[arm]] + 2000.0 * (Q_CARRY - q[arm]) - 100.0 * qd[arm]
        tau[fingers] = law(q, qd, 1.0)
        data.ctrl[act] = tau
        pushing = 0.5 + hold_s <= t
        data.xfrc_applied[cube.id, :3] = rot @ [push_n, 0, 0] if pushing else 0.0
        mujoco.mj_step(model, data, steps)
        rot = tcp.xmat.reshape(3, 3)
        out["fingers"][k] = data.qpos[qadr[fingers]]
        out["cube"][k] = rot.T @ (data.xpos[cube.id] - tcp.xpos)
        out["t"][k] = data.time
    return out


@pytest.fixture(scope="module")
def held() -> dict[str, np.ndarray]:
    return _hold(push_n=2.0, hold_s=10.0)


def test_a_long_hold_does_not_creep_down_the_grip(held: dict[str, np.ndarray]) -> None:
    t, cube = held["t"], held["cube"]
    hold = (t >= 0.5) & (t < 10.5)
    assert np.all(held["fingers"][hold] > 0.002)  # closed on the cube, not past it
    # with MuJoCo's default soft contact pads the cube slid 19 mm in these 10 s down the grip
    # (along tcp z); with the stiff pads (solref 4 ms, session 6) 0.08 mm
    drift = cube[hold] - cube[hold][0]
    assert np.abs(drift).max() < 0.3e-3, np.abs(drift).max(axis=0)


def test_a_sideways_load_does_not_walk_the_finger_pair(held: dict[str, np.ndarray]) -> None:
    t, fingers, cube = held["t"], held["fingers"], held["cube"]
    push = t >= 10.5
    # 2 N along the finger axis: the centring holds the pair 2 N / (2 kp) = 0.25 mm off centre
    # (finger difference 0.5 mm); the old law had no restoring force: one finger went to its
    # open stop (difference 11.2 mm, the cube 5.7 mm off the tcp). Measured 0.50 / 0.25 mm.
    assert np.abs(fingers[push, 0] - fingers[push, 1]).max() < 0.7e-3
    assert np.abs(cube[push, 0]).max() < 0.5e-3
    # the fingers still squeeze the cube (both closed on it)
    assert fingers[push].min() > 0.002


@pytest.mark.parametrize("solimp", ["0.9 1.2 0.001", "0.9 0.95", "0.9 0.95 0 0.5 2"])
def test_a_bad_finger_pad_impedance_is_named(repo_root: Path, tmp_path: Path, solimp: str) -> None:
    lib = tmp_path / "lib"
    shutil.copytree(repo_root / "modules_xml", lib)
    xml = lib / "gripper.xml"
    text = xml.read_text()
    assert text.count('solimp="0.999 0.9999 0.001 0.5 2"') == 2
    xml.write_text(text.replace('solimp="0.999 0.9999 0.001 0.5 2"', f'solimp="{solimp}"', 1))
    with pytest.raises(ModuleError, match=r"gripper.*field 'solimp'.*accepted: 3 or 5 numbers"):
        ModuleLibrary.from_folder(lib)


def test_the_shipped_finger_pads_reach_the_model() -> None:
    model = build_world(Assembly.from_string(SEQ), SceneSetup.load("pick_place"))
    pads = [g for g in range(model.ngeom) if model.geom_priority[g] == 1]
    names = sorted(model.geom(g).name for g in pads)
    assert len(names) == 2 and all("finger" in n for n in names), names
    for g in pads:
        np.testing.assert_allclose(model.geom_solref[g], [0.001, 1.0])
        np.testing.assert_allclose(model.geom_solimp[g], [0.999, 0.9999, 0.001, 0.5, 2.0])
    # the cube (priority 0) keeps MuJoCo's default contact: the pads' parameters are used
    assert model.geom_priority[model.geom("object").id] == 0


def test_the_controller_equals_the_reference_law_through_a_grasp() -> None:
    """tests/reference_law.py's gripper law (updated with this law) and the library's agree to
    1e-12 on every finger and joint over a closed-loop pick-and-place run of the test robot:
    closing, squeezing the cube through the transport, opening."""
    assembly = Assembly.from_string(PP_SEQ)
    scene = SceneSetup.load("pick_place")
    world = build_world(assembly, scene)
    data = load_traj(FIX / "pp_shipped.npz")
    ref = TaskReference.from_arrays(
        data["t"], data["position"], data["quaternion"], 0.002, {"grip": data["grip"]}
    )
    arm = ControlModel.from_assembly(assembly, scene.base_pose)
    ctl = Controller(arm, ref, Gains(), None, ik_seed=PP_SEED)
    law = ReferenceController(arm, ref, Gains(), None, PP_SEED)
    plant = MujocoPlant(world, assembly, PlantOptions())
    taus, ref_taus, shift = [], [], []
    for _ in range(20000):
        s = plant.read()
        cmd = ctl.step(s.q, s.qd)
        taus.append(cmd.tau)
        ref_taus.append(law.step(np.array(s.q), np.array(s.qd)))
        shift.append(s.q[arm.grippers[0]] - s.q[arm.grippers[1]])
        plant.apply(cmd.tau)
        plant.advance()
        if cmd.ref_index >= len(ref) + 50:
            break
    assert cmd.ref_index >= len(ref) + 50, cmd.phase  # tracked to its end and held
    tau, tau_ref = np.array(taus), np.array(ref_taus)
    fingers = tau[:, arm.grippers]
    assert fingers.mean(axis=1).max() == pytest.approx(20.0)  # the squeeze ran at its limit
    assert np.abs(fingers).max() > 20.5  # and the centring on top of it
    assert np.abs(np.array(shift)).max() > 1e-5  # (the fingers' difference it acted on)
    np.testing.assert_allclose(tau, tau_ref, rtol=0, atol=1e-12)
