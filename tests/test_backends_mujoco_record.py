"""The MuJoCo plant's log recorder (issue 13's logged loop) against what it replaces: each
tick's ``true_state()`` and ``observe()`` stacked row by row. The columns must be equal bit
for bit (dtype, shape, bytes) through contacts (the pen on the door, the fingers on the
cube), force pulses, the task object and the measurement delay; and the loop's log with the
recorder must equal the log of the same run through ``TickLog.add``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.assembly.assembly import Assembly
from flexauto.backends import (
    ForcePulse,
    MujocoPlant,
    PlantOptions,
    SceneSetup,
    build_world,
    plan_contact,  # fmt: skip
)
from flexauto.backends.base import JointState, Plant
from flexauto.control import Controller, ControlModel, Gains, TaskReference
from flexauto.control.controller import Command
from flexauto.control.loop import COLUMNS, TickLog, run_loop
from flexauto.control.reference import load_traj

FIX = Path(__file__).parent / "fixtures" / "control"
SEED = np.array([0.0, 0.6, -1.2, 0.0, -0.9, 0.0])  # a start near the door's first pose

PULSE = ForcePulse.along(30.0, start=0.1, duration=0.3, axis=(0, 1, 0))
CASES = [
    ("door", "pen", PlantOptions()),
    ("pick_place", "gripper", PlantOptions()),
    ("pick_place", "gripper", PlantOptions.realistic((PULSE,))),
]


def _plant(scene: str, tool: str, options: PlantOptions) -> MujocoPlant:
    a = Assembly.from_string(f"base,pb145,link350,pb145,link350,pb115,{tool}")
    return MujocoPlant(build_world(a, SceneSetup.load(scene), visual=False), a, options)


def _torques(k: int, rng: np.random.Generator, nv: int) -> np.ndarray:
    tau = np.array([0.0, 40.0, 25.0, 0.0, 8.0, 0.0])  # towards the scene, then pushing
    u = tau + rng.normal(0.0, 2.0, 6) if k > 100 else rng.normal(0.0, 5.0, 6)
    return np.append(u, -np.ones(nv - 6))  # fingers closing (a pen: its slide)


def _between_the_fingers(plant: MujocoPlant) -> None:
    """The task object moved to the tool's centre point (its free joint's position), still."""
    m, d = plant.model, plant.data
    joint = m.body_jntadr[plant._object]
    d.qpos[m.jnt_qposadr[joint] : m.jnt_qposadr[joint] + 3] = plant._tcp_xpos
    d.qvel[m.jnt_dofadr[joint] : m.jnt_dofadr[joint] + 6] = 0.0


def _stacked(rows: list[tuple]) -> dict[str, np.ndarray]:
    """The plain code: each tick's true state and observation, stacked."""
    out = {k: np.array([getattr(true, k) for true, _ in rows]) for k in ("t", "q", "qd")}
    for key in rows[0][1]:
        out[key] = np.array([obs[key] for _, obs in rows])
    return out


@pytest.mark.parametrize(("scene", "tool", "options"), CASES)
def test_recorder_equals_true_state_and_observe(
    scene: str, tool: str, options: PlantOptions
) -> None:
    plant = _plant(scene, tool, options)
    recorder = plant.recorder(700)
    assert "0 rows" in repr(recorder)
    rng, rows, contacts = np.random.default_rng(5), [], 0
    plant.mark_task_start()
    for k in range(600):
        plant.apply(_torques(k, rng, len(plant._qadr)))
        rows.append((plant.true_state(), plant.observe()))
        recorder.record()
        contacts += plant.data.ncon > 0
        if 150 <= k < 400 and plant._object >= 0:  # the cube held at the tcp: tool contacts
            _between_the_fingers(plant)
        plant.advance()
    assert contacts > 50  # (the contacts were read)
    got, want = recorder.arrays(), _stacked(rows)
    assert got.keys() == want.keys()
    assert ("object_pose" in got) == (scene == "pick_place")
    assert np.any(want["force"] > 0) == (scene == "pick_place")  # the fingers on the cube
    assert np.any(want["collisions"] > 0)  # the arm on the scene
    assert np.any(want["pulse"] != 0) == bool(options.pulses)
    for key, value in want.items():
        assert got[key].dtype == value.dtype, key
        assert got[key].shape == value.shape, key
        assert got[key].tobytes() == value.tobytes(), key  # bit for bit, -0.0 too


class _Bare(Plant):
    """A plant that writes no log columns itself (hardware)."""

    def read(self) -> JointState:
        return JointState(0.0, np.zeros(2), np.zeros(2))

    def apply(self, tau: object) -> None:
        pass

    def advance(self) -> None:
        pass


def test_a_plant_has_no_recorder_by_default() -> None:
    assert _Bare().recorder(10) is None


def test_loop_log_with_the_recorder_equals_the_logged_observations() -> None:
    """Both logs of the same ticks (two plants stepped with the same torques) equal."""
    a, b = (_plant("pick_place", "gripper", PlantOptions()) for _ in range(2))
    via_add, via_recorder = TickLog(700), TickLog(700, b.recorder(700))
    rng = np.random.default_rng(2)
    for k in range(600):
        u = _torques(k, rng, len(a._qadr))
        cmd = Command(u, u[:6] * 2, u[:6] * 3, u[:6] * 4, k % 5, k - 3, bool(k % 2))
        for plant in (a, b):
            plant.apply(u)
        via_add.add(cmd, a.true_state(), a.observe())
        via_recorder.add_command(cmd)
        assert via_recorder.recorder is not None
        via_recorder.recorder.record()
        for plant in (a, b):
            if 150 <= k < 400:
                _between_the_fingers(plant)
            plant.advance()
    got, want = via_recorder.arrays(), via_add.arrays()
    assert np.any(want["force"] > 0) and np.any(want["collisions"] > 0)
    assert list(got) == list(want) == [*COLUMNS, "object_pose"]
    for key, value in want.items():
        assert got[key].dtype == value.dtype and got[key].tobytes() == value.tobytes(), key


class _Observed(MujocoPlant):
    """The MuJoCo plant without its recorder: the loop logs ``true_state()``, ``observe()``."""

    def recorder(self, capacity: int) -> None:  # type: ignore[override]
        return None


def test_the_door_loop_logs_the_same_with_the_recorder() -> None:
    """The whole closed loop on the door (start-up, point-to-point, tracking with the pen on
    the door, the fused tick): the log of ``TickLog.add_command`` plus the recorder's
    columns equals the log of ``TickLog.add(cmd, true_state(), observe())`` bit for bit."""
    assembly = Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")
    scene = SceneSetup.load("door")
    world = build_world(assembly, scene, visual=False)
    data = load_traj(FIX / "door_traj.npz")
    contact = plan_contact(world, data["position"], data["quaternion"], 0.01)
    ref = TaskReference.from_arrays(data["t"] * 1.5, contact.position, data["quaternion"],
                                    0.002, {"contact": contact.weight})  # fmt: skip
    arm = ControlModel.from_assembly(assembly, scene.base_pose)
    logs = []
    for kind in (MujocoPlant, _Observed):
        ctl = Controller(arm, ref, Gains(), scene.wrench, ik_seed=SEED)
        plant = kind(world, assembly, PlantOptions(), arm.full_q(np.zeros(arm.n)))
        log, _, error = run_loop(plant, ctl, ref, 0.1, 60.0)
        assert error is None
        logs.append(log)
    got, want = logs
    assert np.any(want["force"] > 0) and set(np.unique(want["phase"])) >= {0, 1, 2}
    assert list(got) == list(want)
    for key, value in want.items():
        assert got[key].dtype == value.dtype and got[key].tobytes() == value.tobytes(), key
