"""The twin as a dm_control environment, driven by the generated controller."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends.dm_env import make_environment
from flexauto.control import Controller, ControlModel, TaskReference, plan_start
from flexauto.errors import BackendError

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"


def test_specs_reset_and_step() -> None:
    env = make_environment(Assembly.from_string(SEQ), "door")
    spec = env.action_spec()
    assert spec.shape == (6,) and spec.maximum[0] == pytest.approx(75.504)
    ts = env.reset()
    assert ts.first() and ts.observation["q"].shape == (7,)
    assert set(env.observation_spec()) == {"q", "qd", "tcp_position", "tcp_quaternion", "force"}
    t0 = env.physics.data.time
    ts = env.step(np.zeros(6))
    assert env.physics.data.time == pytest.approx(t0 + 0.002)  # 500 Hz over 2 kHz physics


def test_controller_drives_the_environment() -> None:
    assembly = Assembly.from_string(SEQ)
    ref = TaskReference.from_npz(FIX / "door_traj.npz")
    arm = ControlModel.from_assembly(assembly)
    plan = plan_start(arm, ref, np.zeros(6))
    ctl = Controller(arm, ref, ik_seed=plan.seed)
    env = make_environment(assembly, None)
    ts = env.reset()
    worst = 0.0
    for _ in range(750):  # 1.5 s of the start-up motion
        obs = ts.observation
        cmd = ctl.step(obs["q"], obs["qd"])
        ts = env.step(cmd.tau[arm.arm])
        if ctl.phase_name == "p2p":
            worst = max(worst, float(np.abs(cmd.q_d - ts.observation["q"][arm.arm]).max()))
    assert ctl.phase_name == "p2p" and not ctl.fault
    assert 0.0 < worst < 2e-3  # [rad]


def test_reward_follows_a_position_reference() -> None:
    assembly = Assembly.from_string(SEQ)
    env = make_environment(assembly, None)
    ts = env.reset()
    here = ts.observation["tcp_position"]
    far = here + np.array([0.0, 0.0, 0.01])  # 10 mm away: reward exp(-10)
    env = make_environment(assembly, None, reference=np.stack([here, far]))
    env.reset()
    ts = env.step(np.zeros(6))
    assert 0.0 < ts.reward < 1.0  # the arm sags a little under gravity within 2 ms
    ts = env.step(np.zeros(6))
    assert ts.reward == pytest.approx(np.exp(-10.0), rel=0.2)
    assert ts.last()  # the reference has run out


def test_reference_of_the_wrong_shape_is_refused() -> None:
    with pytest.raises(BackendError, match=r"\(T, 3\) tcp positions"):
        make_environment(Assembly.from_string(SEQ), None, reference=np.zeros((5, 4)))
