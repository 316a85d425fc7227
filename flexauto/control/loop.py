"""The control loop of :func:`~flexauto.control.run.run_task`: every 2 ms read the plant,
step the controller, apply its torques, log the tick and advance the plant, until the
reference has ended and the settling time has passed (or a guard stopped the controller, or
the plant faulted); and ``run.json``'s ``timing`` from what the loop's clock saw.

The log keeps each tick's :class:`~flexauto.control.controller.Command`, the plant's true
:class:`~flexauto.backends.base.JointState` and its observation as they came (three list
appends a tick) and builds the columns after the loop.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from flexauto.backends.base import Plant
from flexauto.control.controller import PHASES, Controller
from flexauto.control.reference import TaskReference

__all__ = ["COMMANDED", "LoopTime", "TickLog", "run_loop", "tick_timing"]

_NAN, _NAN3, _NAN4, _ZERO3 = float("nan"), np.full(3, np.nan), np.full(4, np.nan), np.zeros(3)
_STOPPED = PHASES.index("stopped")
# the log's columns from each tick's Command, true JointState and plant observation
COMMANDED = ("tau", "q_d", "qd_d", "phase", "ref_index")
_OBSERVED = (("force", "force", 0.0), ("collisions", "collisions", 0),
             ("tip_position", "tcp_position", _NAN3), ("tip_quaternion", "tcp_quaternion", _NAN4),
             ("pulse", "pulse", _ZERO3))  # fmt: skip


class TickLog:
    """The loop's log: per tick the controller's command, the plant's true state and its
    observation, kept as they came (three list appends a tick: in a 500 Hz Python loop that
    is cheaper than splitting them into columns, or writing preallocated rows, as it runs).

    :meth:`arrays` builds the columns (``t, q, qd, tau, q_d, qd_d, phase, ref_index, force,
    collisions, tip_position, tip_quaternion, pulse`` and ``object_pose`` where observed).
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity  # rows at most
        self.ticks = 0  # controller steps timed (a plant fault can come between step and row)
        self.commands: list[Any] = []  # Command per row
        self.states: list[Any] = []  # JointState per row
        self.observations: list[Mapping[str, Any]] = []  # Plant.observe() per row

    def __repr__(self) -> str:
        return f"TickLog({len(self.states)} rows, capacity {self.capacity})"

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns, ``(K, ...)`` each for K rows (empty: no row)."""
        if not self.states:
            return {}
        out = {
            "t": np.array([s.t for s in self.states]),
            "q": np.array([s.q for s in self.states]),
            "qd": np.array([s.qd for s in self.states]),
        }
        for key in COMMANDED:
            out[key] = np.array([getattr(c, key) for c in self.commands])
        obs = self.observations
        for key, name, default in _OBSERVED:
            out[key] = np.array([o.get(name, default) for o in obs])
        pose = [o["object_pose"] for o in obs if "object_pose" in o]
        if pose:
            out["object_pose"] = np.array(pose)
        return out

    def clear(self) -> None:
        """Drop the rows (after :meth:`arrays`); ``ticks`` stays."""
        self.commands.clear()
        self.states.clear()
        self.observations.clear()


def run_loop(
    plant: Plant, ctl: Controller, reference: TaskReference, settle: float, max_time: float
) -> tuple[dict[str, np.ndarray], LoopTime, Exception | None]:
    """Run the loop on ``plant`` until ``settle`` [s] after the reference's end (or a
    guard's stop, then ``settle`` more), at most ``max_time`` [s] of plant time.

    Returns:
        The log's columns (empty when no tick was logged), the loop's timing, and the
        exception the plant raised (a CAN drive fault; None: none), the log up to it kept.
    """
    end_tick = len(reference) + round(settle / reference.dt)
    max_ticks = round(max_time / reference.dt)
    log = TickLog(max_ticks)
    ticks, physics = np.empty(max_ticks), np.empty(max_ticks)
    periods = [0]
    # the log keeps two new tuples a tick (the Command, the JointState): with the collector
    # on, that starts a collection inside a tick every ~250 ticks (door run: young passes of
    # ~0.1 ms, every tenth one ~3 ms). The loop makes no reference cycles:
    # it runs without the collector, and the rows are freed (by reference counting, nothing
    # left for the collector to scan) once the columns are built
    collecting = gc.isenabled()
    gc.disable()
    try:
        wall0, cpu0 = time.perf_counter(), time.thread_time()
        try:
            _ticks(plant, ctl, settle, log, ticks, physics, periods, end_tick, reference.dt)
            error = None
        except Exception as exc:  # a plant fault (e.g. a CAN drive): keep the log up to here
            error = exc
        wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
        columns, rows = log.arrays(), len(log.states)
        log.clear()
    finally:
        if collecting:
            gc.enable()
    advanced = min(periods[0], rows)  # logged ticks whose advance returned
    timed = LoopTime(wall, cpu, ticks[: log.ticks].copy(), physics[:advanced].copy(), periods[0])
    return columns, timed, error


def _ticks(
    plant: Plant,
    ctl: Controller,
    settle: float,
    log: TickLog,
    ticks: np.ndarray,
    physics: np.ndarray,
    periods: list[int],
    end_tick: int,
    dt: float,
) -> None:
    """Run the loop: each tick's row goes into ``log``, each controller step's time [s] into
    ``ticks``, each logged tick's ``advance`` time [s] into ``physics``; ``periods[0]``
    counts the control periods simulated."""
    follow = getattr(plant, "follow_reference", None)
    read, apply, advance = plant.read, plant.apply, plant.advance
    true_state, observe = plant.true_state, plant.observe
    step, full_q, clock = ctl.step, ctl.arm.full_q, time.perf_counter
    commanded, state, observed = log.commands.append, log.states.append, log.observations.append
    for n in range(log.capacity):
        s = read()
        c0 = clock()
        cmd = step(s.q, s.qd)
        ticks[n] = clock() - c0
        log.ticks = n + 1
        if cmd.ref_index == 0:
            plant.mark_task_start()
        apply(cmd.tau)
        if follow is not None:  # a position-mode plant (CAN drives in mode 7/8) follows q_d
            follow(full_q(cmd.q_d))
        true = true_state()
        obs = observe()
        commanded(cmd)
        state(true)
        observed(obs)
        a0 = clock()
        advance()
        physics[n] = clock() - a0
        periods[0] = n + 1
        stopped = cmd.phase == _STOPPED
        if cmd.ref_index >= end_tick or (stopped and n > 0):
            if stopped:
                for _ in range(round(settle / dt)):
                    s = read()
                    c = step(s.q, s.qd)
                    apply(c.tau)
                    if follow is not None:
                        follow(full_q(c.q_d))
                    advance()
                    periods[0] += 1
            break


class LoopTime(NamedTuple):
    """What the loop's clock saw: wall and thread CPU time of the whole loop [s], the
    controller's and the plant's time per logged tick [s] (``(K,)`` each) and the control
    periods simulated (the logged ticks and any settling after a guard stopped the run)."""

    wall: float
    cpu: float
    controller: np.ndarray
    plant: np.ndarray
    periods: int


def tick_timing(loop: LoopTime, dt: float, setup_s: float, run_s: float) -> dict[str, float]:
    """``run.json``'s ``timing``: the controller step median and 99th percentile [us], the
    plant's ``advance`` median [us] (physics, for the MuJoCo twin), and the real-time factor
    (simulated time over wall time) of the loop (start-up, task and settling:
    ``real_time_factor``; on the loop thread's CPU time: ``real_time_factor_cpu``) and of
    the whole :func:`~flexauto.control.run.run_task` call (``run_real_time_factor``: also
    the set-up before the loop, ``setup_s`` — scene, reference, start-up planning, press
    calibration, controller — and the checks after it, ``checks_s`` — the collision rules
    on every measured configuration, forward kinematics of the log, metrics)."""
    sim = loop.periods * dt
    return {
        "tick_us_median": float(np.median(loop.controller) * 1e6),
        "tick_us_p99": float(np.percentile(loop.controller, 99) * 1e6),
        "plant_us_median": float(np.median(loop.plant) * 1e6) if loop.plant.size else _NAN,
        "real_time_factor": sim / loop.wall,
        "real_time_factor_cpu": sim / loop.cpu if loop.cpu > 0 else float("inf"),
        "run_real_time_factor": sim / run_s,
        "loop_s": loop.wall,
        "setup_s": setup_s,
        "checks_s": max(run_s - setup_s - loop.wall, 0.0),
        "run_s": run_s,
    }
