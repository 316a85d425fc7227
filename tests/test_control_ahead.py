"""The CLIK step computed ahead on a worker thread (flexauto/control/ahead.py): the commands
equal the plain ticks' bit for bit over a closed-loop door run, a result is used only for
the inputs it was computed from, and the worker stops."""

from __future__ import annotations

import threading
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import flexauto.control.ahead as ahead_module
from flexauto.assembly.assembly import Assembly
from flexauto.backends import MujocoPlant, PlantOptions, SceneSetup, build_world, plan_contact
from flexauto.control import Controller, ControlModel, Gains, TaskReference
from flexauto.control.ahead import ClikAhead, worth_computing_ahead
from flexauto.control.fused_tick import clik_step
from flexauto.control.loop import run_loop
from flexauto.control.reference import load_traj

FIX = Path(__file__).parent / "fixtures" / "control"
SEQ = "base,pb145,link350,pb145,link350,pb115,pen"
SEED = np.array([0.0, 0.6, -1.2, 0.0, -0.9, 0.0])  # a start near the door's first pose


def _door() -> tuple[ControlModel, TaskReference, np.ndarray, MujocoPlant]:
    assembly = Assembly.from_string(SEQ)
    scene = SceneSetup.load("door")
    world = build_world(assembly, scene)
    data = load_traj(FIX / "door_traj.npz")
    contact = plan_contact(world, data["position"], data["quaternion"], 0.01)
    # the first 2 s of the task, 1.2 x re-timed: tracking, contact and some clipped ticks
    keep = data["t"] <= 2.0
    ref = TaskReference.from_arrays(
        data["t"][keep] * 1.2,
        contact.position[keep],
        data["quaternion"][keep],
        0.002,
        {"contact": contact.weight[keep]},
    )
    arm = ControlModel.from_assembly(assembly, scene.base_pose)
    return arm, ref, scene.wrench, MujocoPlant(world, assembly, PlantOptions())


@pytest.fixture
def patient(monkeypatch: pytest.MonkeyPatch) -> None:
    """Workers that use a step however late they wake (a loaded machine is slow): the tests
    then see steps computed ahead whatever the load."""
    monkeypatch.setattr(ahead_module, "LATE", 1.0)


@pytest.mark.usefixtures("patient")
def test_commands_computed_ahead_equal_the_plain_ticks_bit_for_bit() -> None:
    """Two controllers step on the same measurements, one computing each next CLIK step on
    its worker while the other runs its own tick on the main thread (so the worker runs
    beside other pinocchio calls); every field of every command is the same."""
    arm, ref, wrench, plant = _door()
    plain = Controller(arm, ref, Gains(), wrench, ik_seed=SEED)
    ahead = Controller(arm, ref, Gains(), wrench, ik_seed=SEED)
    phases = set()
    with ahead.computing_ahead() as worker:
        assert worker is not None
        while True:
            s = plant.read()
            cmd = ahead.step(s.q, s.qd)
            expected = plain.step(s.q, s.qd)
            for a, b in zip(cmd, expected, strict=True):
                assert np.array_equal(a, b), (cmd, expected)
            phases.add(cmd.phase)
            plant.apply(cmd.tau)
            worker.start()
            plant.advance()
            if cmd.ref_index >= len(ref) + 20:
                break
    assert phases == {0, 1, 2, 3}  # start-up IK, point-to-point, tracking and hold
    assert worker.hits > 500  # the worker's steps were used
    assert worker.hits + worker.misses <= len(ref) + 21
    assert not worker._thread.is_alive() and ahead._ahead is None


def test_a_step_is_used_only_for_the_inputs_it_was_computed_from() -> None:
    arm, ref, wrench, _ = _door()
    ctl = Controller(arm, ref, Gains(), wrench)
    step = clik_step(ctl, own_data=True)
    worker = ClikAhead(step, late=1.0)  # (however late it wakes)
    pose = arm.tcp_pose(SEED)  # a reference row at the state's own pose: no limit clips
    row = [*pose.translation, *[0.0] * 12, *pose.quaternion]  # [p; p̈; ω̇; ṗ; ω; quat]
    q0, qd0, qd1 = SEED.tolist(), [0.01] * 6, [0.02] * 6
    expected = step(row, q0, qd0)
    assert expected is not None
    assert worker.take(row, q0, qd0) is None  # nothing submitted
    worker.submit(row, q0, qd0)
    assert worker.take(row, q0, qd0) is None  # not started: taken back, the tick computes it
    assert (worker.hits, worker.misses) == (0, 1)
    hits = 0
    for _ in range(50):
        worker.submit(row, q0, qd0)
        worker.start()
        time.sleep(0.002)  # (the worker's turn: the loop steps the plant here)
        got = worker.take(row, q0, qd0)
        if got is not None:  # (None: the worker had not picked it up yet)
            assert got[0] is not None and len(got[0]) == len(expected)
            for a, b in zip(got[0], expected, strict=True):
                assert np.array_equal(a, b)
            hits += 1
    assert hits == worker.hits > 0
    worker.submit(row, q0, qd0)
    worker.start()
    assert worker.take(row, list(q0), qd0) is None  # equal values, another state: not used
    worker.submit(row, q0, qd0)
    worker.submit(row, q0, qd1)  # the first, not taken, is dropped
    worker.start()
    assert worker.take(row, q0, qd0) is None
    worker.close()
    worker.close()  # (twice: nothing more)
    assert not worker._thread.is_alive()


def test_a_worker_whose_step_raises_hands_the_tick_back() -> None:
    def broken(row, q0, qd0):  # type: ignore[no-untyped-def]
        raise FloatingPointError("bad row")

    worker = ClikAhead(broken)
    for _ in range(20):
        q0: list[float] = [0.0]
        worker.submit((), q0, q0)
        worker.start()
        assert worker.take((), q0, q0) is None  # the tick computes (and raises) it itself
    worker.close()
    assert worker.misses == 20 and worker.hits == 0


def _in_a_pool_worker() -> bool:
    import flexauto.control.ahead as ahead

    ahead.os.getloadavg = lambda: (0.0, 0.0, 0.0)  # (this child's module: an idle machine
    ahead.os.sched_getaffinity = lambda pid: {0, 1}  # with two cores)
    return worth_computing_ahead()


def test_pool_workers_do_not_compute_ahead() -> None:
    with ProcessPoolExecutor(max_workers=1) as pool:
        assert pool.submit(_in_a_pool_worker).result() is False


@pytest.mark.usefixtures("patient")
def test_the_loop_computes_ahead_on_the_mujoco_twin_where_asked() -> None:
    arm, ref, wrench, plant = _door()
    ctl = Controller(arm, ref, Gains(), wrench, ik_seed=SEED)
    before = threading.active_count()
    _, timed, error = run_loop(plant, ctl, ref, settle=0.0, max_time=8.0, ahead=True)
    assert error is None and timed.ahead > 500
    assert threading.active_count() == before  # the worker stopped with the loop
    arm, ref, wrench, plant = _door()
    ctl = Controller(arm, ref, Gains(), wrench, ik_seed=SEED)
    _, timed, _ = run_loop(plant, ctl, ref, settle=0.0, max_time=8.0, ahead=False)
    assert timed.ahead == 0


def test_computing_ahead_needs_a_free_core(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    os = ahead_module.os
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.7, 0.7, 0.7))
    assert worth_computing_ahead()
    monkeypatch.setattr(os, "getloadavg", lambda: (1.6, 0.7, 0.7))  # the other core busy
    assert not worth_computing_ahead()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert not worth_computing_ahead()  # one core


def test_a_worker_woken_late_leaves_the_step_to_the_tick() -> None:
    calls: list[int] = []

    def step(row, q0, qd0):  # type: ignore[no-untyped-def]
        calls.append(1)

    worker = ClikAhead(step, late=0.0)  # every wake-up is late
    for _ in range(10):
        q0: list[float] = [0.0]
        worker.submit((), q0, q0)
        worker.start()
        time.sleep(0.002)
        assert worker.take((), q0, q0) is None
    worker.close()
    assert not calls and worker.misses == 10
