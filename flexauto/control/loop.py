"""The control loop of :func:`~flexauto.control.run.run_task`: every 2 ms read the plant,
step the controller, apply its torques, log the tick and advance the plant, until the
reference has ended and the settling time has passed (or a guard stopped the controller, or
the plant faulted); and ``run.json``'s ``timing`` from what the loop's clock saw.

The log writes each tick's :class:`~flexauto.control.controller.Command`, the plant's true
:class:`~flexauto.backends.base.JointState` and its observation into preallocated columns;
a plant with a recorder (:meth:`~flexauto.backends.base.Plant.recorder`: the MuJoCo twin)
writes its own columns from its buffers instead of building both each tick: the same
values bit for bit (``tests/test_backends_mujoco_record.py``); the door loop's mean thread
CPU per control period ~7-9 us less (fastest of 10-12 runs, same-process A/B, load 2-7).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from flexauto.backends.base import Plant, Recorder
from flexauto.control.controller import PHASES, Controller
from flexauto.control.reference import TaskReference

__all__ = ["COLUMNS", "COMMANDED", "LoopTime", "TickLog", "run_loop", "tick_timing"]

_NAN, _NAN3, _NAN4, _ZERO3 = float("nan"), np.full(3, np.nan), np.full(4, np.nan), np.zeros(3)
_STOPPED = PHASES.index("stopped")
# the log's columns: from each tick's true JointState, its Command and the plant observation
# (the observation's key and the value when a plant does not observe it)
COMMANDED = ("tau", "q_d", "qd_d", "phase", "ref_index")
COLUMNS = ("t", "q", "qd", *COMMANDED, "force", "collisions", "tip_position",
           "tip_quaternion", "pulse")  # fmt: skip
_KEYS = {"tip_position": "tcp_position", "tip_quaternion": "tcp_quaternion"}  # log: observe
_OBSERVED = (("force", 0.0), ("collisions", 0), ("tcp_position", _NAN3),
             ("tcp_quaternion", _NAN4), ("pulse", _ZERO3))  # fmt: skip


class TickLog:
    """The loop's log: one preallocated array per column (``capacity`` rows, shaped and
    typed by the first row), each tick's values written into its row; ``object_pose`` has
    its own row count (a plant observes it or not).

    Writing rows keeps nothing of a tick alive: its arrays go back to numpy's and Python's
    free lists, where the next tick finds them in cache. Keeping them (one list append per
    value, as the loop once did) let the run's memory grow by every tick's arrays, which
    cost the door loop ~8 % more CPU per tick (same-process A/B, 10 runs, load ~5).
    """

    def __init__(self, capacity: int, recorder: Recorder | None = None) -> None:
        self.capacity = capacity  # rows at most
        self.recorder = recorder  # writes the plant's columns itself (None: add's arguments)
        self.ticks = 0  # controller steps timed (a plant fault can come between step and row)
        self.rows = 0
        self._columns: tuple[np.ndarray, ...] = ()
        self._pose: np.ndarray | None = None
        self._pose_rows = 0

    def __repr__(self) -> str:
        return f"TickLog({self.rows} rows, capacity {self.capacity})"

    def add(self, cmd: Any, true: Any, obs: Mapping[str, Any]) -> None:
        """One tick's row: the Command, the true JointState and the observation."""
        n = self.rows
        if not self._columns:
            values = (true.t, true.q, true.qd, cmd.tau, cmd.q_d, cmd.qd_d, cmd.phase,
                      cmd.ref_index, *[obs.get(k, v) for k, v in _OBSERVED])  # fmt: skip
            self._columns = tuple(
                np.empty((self.capacity, *np.shape(v)), dtype=np.asarray(v).dtype) for v in values
            )
        # each column written in turn, unrolled (no tuple of the row's values, no zip: a
        # tick's row is ~1 us of a ~100 us logged tick); the order of COLUMNS and _OBSERVED
        t, q, qd, tau, q_d, qd_d, phase, ref, force, collisions, pos, quat, pulse = self._columns
        get = obs.get
        t[n], q[n], qd[n] = true.t, true.q, true.qd
        tau[n], q_d[n], qd_d[n] = cmd.tau, cmd.q_d, cmd.qd_d
        phase[n], ref[n] = cmd.phase, cmd.ref_index
        force[n], collisions[n] = get("force", 0.0), get("collisions", 0)
        pos[n], quat[n] = get("tcp_position", _NAN3), get("tcp_quaternion", _NAN4)
        pulse[n] = get("pulse", _ZERO3)
        pose = obs.get("object_pose")
        if pose is not None:
            if self._pose is None:
                self._pose = np.empty((self.capacity, *np.shape(pose)))
            self._pose[self._pose_rows] = pose
            self._pose_rows += 1
        self.rows = n + 1

    def add_command(self, cmd: Any) -> None:
        """One tick's row with a :attr:`recorder` (its ``record`` writes the plant's true
        state and observation): the Command's columns.

        (Keeping the Commands instead, stacked after the run, writes less per tick but costs
        more per run: every kept tuple is one more object for each garbage collection to
        walk, and the stacking comes after the loop: door loop, mean thread CPU per period
        over whole runs, same-process A/B, load ~7.)"""
        n = self.rows
        if not self._columns:
            self._columns = tuple(
                np.empty((self.capacity, *np.shape(v)), dtype=np.asarray(v).dtype)
                for v in (cmd.tau, cmd.q_d, cmd.qd_d, cmd.phase, cmd.ref_index)
            )
        tau, q_d, qd_d, phase, ref = self._columns
        tau[n], q_d[n], qd_d[n] = cmd.tau, cmd.q_d, cmd.qd_d
        phase[n], ref[n] = cmd.phase, cmd.ref_index
        self.rows = n + 1

    def arrays(self) -> dict[str, np.ndarray]:
        """The columns, ``(K, ...)`` each for the K rows written (empty: none)."""
        if not self.rows:
            return {}
        n = self.rows
        if self.recorder is not None:
            return self._recorded()
        out = {k: column[:n].copy() for k, column in zip(COLUMNS, self._columns, strict=True)}
        if self._pose is not None:
            out["object_pose"] = self._pose[: self._pose_rows].copy()
        return out

    def _recorded(self) -> dict[str, np.ndarray]:
        """:meth:`arrays` with a recorder: its columns and the Command's, in the same order
        and under the same keys as :meth:`add` writes them."""
        assert self.recorder is not None and self.recorder.rows == self.rows
        plant = self.recorder.arrays()
        n = self.rows
        commanded = {k: c[:n].copy() for k, c in zip(COMMANDED, self._columns, strict=True)}
        out = {k: commanded[k] if k in commanded else plant[_KEYS.get(k, k)] for k in COLUMNS}
        if "object_pose" in plant:
            out["object_pose"] = plant["object_pose"]
        return out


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
    log = TickLog(max_ticks, plant.recorder(max_ticks))
    ticks, physics = np.empty(max_ticks), np.empty(max_ticks)
    periods = [0]
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    try:
        with plant.running():
            _ticks(plant, ctl, settle, log, ticks, physics, periods, end_tick, reference.dt)
        error = None
    except Exception as exc:  # a plant fault (e.g. a CAN drive): keep the log up to here
        error = exc
    wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
    advanced = min(periods[0], log.rows)  # logged ticks whose advance returned
    timed = LoopTime(wall, cpu, ticks[: log.ticks].copy(), physics[:advanced].copy(), periods[0])
    return log.arrays(), timed, error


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
    add, add_command = log.add, log.add_command
    record = log.recorder.record if log.recorder is not None else None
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
        if record is None:
            add(cmd, true_state(), observe())
        else:  # (the plant writes its columns itself: the same values)
            add_command(cmd)
            record()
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
