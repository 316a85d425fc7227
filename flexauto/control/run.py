"""One run of a task on a plant: ``run_task(assembly, trajectory, scene=...) -> RunResult``.

Set-up, all from data: the scene is moved to the trajectory's task frames, the pressing
part of the reference is offset into the surface (:mod:`flexauto.backends.contact`), the
controller is generated from the module data, the start-up branch is planned, then the loop
(:mod:`flexauto.control.loop`) reads the plant, steps the controller and applies its torques
every 2 ms until the reference has ended and ``settle`` seconds have passed (or a guard
tripped).

Timing: with ``RunOptions.time_law`` the ranked time law of synthesis
(:mod:`flexauto.control.time_law`) is executed from its start configuration: the reference
is the ranked joint path's tcp, so the CLIK closes the task-space loop around exactly what
was ranked (while a spring tool presses, at the contact plan's depth: see ``_reference``).
When the planner's dry run needs more than ``SPEED_MARGIN`` of a joint's velocity limit (the
same fraction the ranking used), the task is stretched uniformly and ``run.json``
``retime`` names the joint and the factor. Collisions are judged by the one
rule set (:mod:`flexauto.backends.collision`) on every measured configuration, and so are
touches at any depth (``run.json`` ``touch``); whether the run did its task is
:func:`flexauto.control.verdict.run_failure` (``run.json`` ``failure``, empty when it did).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from flexauto.assembly.arm import VELOCITY_FRACTION, spring_slide
from flexauto.assembly.assembly import Assembly
from flexauto.backends.base import Plant
from flexauto.backends.collision import TOUCH_TOLERANCE, CollisionCheck
from flexauto.backends.contact import ContactPlan, plan_contact, press_depth
from flexauto.backends.mujoco_plant import MujocoPlant, PlantOptions
from flexauto.backends.scene import SceneSetup, build_world
from flexauto.control.calibrate import press_correction
from flexauto.control.controller import PHASES, Controller
from flexauto.control.gains import Gains
from flexauto.control.loop import run_loop, tick_timing
from flexauto.control.metrics import run_metrics
from flexauto.control.model import ControlModel
from flexauto.control.placement import object_target, placement_error
from flexauto.control.planner import StartPlan, plan_start
from flexauto.control.press_blend import FAR, pressed_on_grid
from flexauto.control.reference import TaskReference, trajectory_arrays, trajectory_frames
from flexauto.control.result import RunResult
from flexauto.control.time_law import TimeLaw
from flexauto.control.verdict import path_summary, run_failure, touch_summary, tube_radius
from flexauto.errors import BackendError, ControlError
from flexauto.geometry import SE3

__all__ = ["SPEED_MARGIN", "RunOptions", "RunResult", "run_task"]

SPEED_MARGIN = VELOCITY_FRACTION  # the task is re-timed when it needs more of a joint's limit


@dataclass(frozen=True)
class RunOptions:
    """How to run a task.

    Attributes:
        gains: Controller gains.
        plant: MuJoCo plant options (quantisation, noise, delay, force pulses).
        payload_error: Controller's end-effector mass error (0.3: 30 % too heavy).
        friction_error: Controller's friction error.
        settle: Time the last pose is held after the reference ends [s].
        frames: Task frames to move the scene to (default: the trajectory's, else the
            scene's).
        press_force: Pressing force [N] (default: the scene wrench's tool-axis force when
            the tool has a spring, else no pressing).
        q_rest: Initial arm configuration [rad] (default zero).
        max_time: Abort after this much plant time [s].
        retime: Stretch the task in time when its joint speeds exceed ``SPEED_MARGIN`` of
            the limits (``run.json`` ``retime`` says which joint forced it and by how much).
        time_law: The timing to execute (default: the trajectory's own): the time law
            synthesis ranked (:meth:`TimeLaw.from_joint_trajectory` of ``best/``), whose
            start configuration is then the preferred start-up branch.
        calibrate_press: Correct the press depth for the contact's softness with one static
            hold before the run (:mod:`flexauto.control.calibrate`).
        start_seeds: Arm configurations the start-up IK tries first (e.g. ``q[0]`` of the
            joint path that synthesis verified for this task) [rad].
        plant_factory: ``(world, assembly, plant_options, q0) -> Plant`` (default
            :class:`MujocoPlant`): another backend (the CAN twin) runs the same controller
            and task code. Its world is compiled without the modules' visual geoms.
    """

    gains: Gains = field(default_factory=Gains)
    plant: PlantOptions = field(default_factory=PlantOptions)
    payload_error: float = 0.0
    friction_error: float = 0.0
    settle: float = 0.5
    frames: Mapping[str, SE3] | None = None
    press_force: float | None = None
    q_rest: tuple[float, ...] | None = None
    max_time: float = 120.0
    retime: bool = True
    calibrate_press: bool = True
    start_seeds: tuple[tuple[float, ...], ...] = ()
    time_law: TimeLaw | None = None
    plant_factory: Callable[[mujoco.MjModel, Assembly, PlantOptions, np.ndarray], Plant] | None = (
        None
    )


def run_task(
    assembly: Assembly,
    trajectory: Any,
    scene: str | Path | SceneSetup | None = None,
    options: RunOptions | None = None,
) -> RunResult:
    """Run ``trajectory`` (a ``traj.npz`` path, a mapping of its arrays or a
    ``TaskTrajectory``) with the controller generated for ``assembly`` on the MuJoCo twin.

    A fault the plant raises mid-run (a CAN drive fault) stops the run and is re-raised with
    the run up to that moment attached as ``exc.result`` (a :class:`RunResult`).

    Raises:
        ControlError: Bad trajectory or no start-up solution.
        BackendError: Bad scene or plant options.
    """
    wall0 = time.perf_counter()
    opts = options or RunOptions()
    task, law, reference = _set_up(assembly, trajectory, scene, opts)
    schedule = _schedule(task, law, reference, opts)
    schedule, press = _calibrated(task, assembly, schedule, opts)
    ctl = Controller(task.arm, schedule.reference, opts.gains, task.wrench,
                     ik_seed=schedule.start.seed,
                     startup_via=schedule.start.chosen.via)  # fmt: skip
    factory = opts.plant_factory or MujocoPlant
    plant = factory(task.physics, assembly, opts.plant, task.arm.full_q(task.q_rest))
    setup_s = time.perf_counter() - wall0
    try:
        log, loop, error = run_loop(plant, ctl, schedule.reference, opts.settle, opts.max_time)
    finally:
        plant.close()
    if error is not None and "t" not in log:
        raise error
    result_log = _finish_log(log, task.arm, schedule.reference)
    # the one collision rule set on every measured configuration, at any depth (the plant's
    # own contact count stays in the log as ``robot_contacts``)
    result_log["robot_contacts"] = result_log["collisions"]
    touched = [task.collides.deepest(q) for q in result_log["q"]]
    result_log["touch_depth"] = np.array([d for d, _ in touched])  # (T,) [m]
    result_log["collisions"] = result_log["touch_depth"] > TOUCH_TOLERANCE
    # drives that close their own loop (CAN modes 7, 8): the torque they applied is judged
    drive_torque = getattr(plant, "drive_torque", None)
    applied = drive_torque(len(result_log["t"])) if callable(drive_torque) else None
    if applied is not None and applied.tau is not None:
        result_log["tau_applied"] = applied.tau  # (T, nv) [N m]
    metrics = run_metrics(result_log, task.arm.peak_torque, task.force,
                          free_tool_axis=ctl.clik.free_tool_axis, drive_torque=applied)  # fmt: skip
    sim_time = float(result_log["t"][-1])
    metrics.update(_outcome(task, assembly, result_log, ctl, error))
    metrics["touch"] = touch_summary(result_log["t"], result_log["touch_depth"],
                                     [w for _, w in touched])  # fmt: skip
    off = np.linalg.norm(result_log["tcp_position"] - result_log["ref_position"], axis=1)
    metrics["path"] = path_summary(result_log["t"], off, result_log.get(_TUBE),
                                   result_log["ref_index"] >= 0)  # fmt: skip
    metrics.update(_timing(task, schedule, opts))
    metrics.update(press=press, sim_time_s=sim_time, phases_s=_phases(result_log, task.dt))
    metrics.update(start_plan=_start_plan(schedule.start, ctl), **_settings(opts, task.frames))
    backend_info = getattr(plant, "run_info", None)  # a CAN plant: backend, mode, bus stats
    if callable(backend_info):
        metrics.update(backend_info())
    _add_task_outcome(task, result_log, metrics)
    metrics.update(timing=tick_timing(loop, task.dt, setup_s, time.perf_counter() - wall0))
    metrics["failure"] = run_failure(metrics)  # (RunResult.failure: the same, from metrics)
    result = RunResult(result_log, metrics, task.world, error)
    if error is not None:
        # the plant's fault propagates (callers that stop on it keep working); the run up to
        # the fault rides along as ``error.result`` so the log can still be saved
        with contextlib.suppress(AttributeError):  # exceptions with __slots__ cannot carry it
            error.result = result  # type: ignore[attr-defined]
        raise error
    return result


@dataclass(frozen=True)
class _Task:
    """What :func:`run_task`'s set-up decides from the data, before the timing is planned."""

    setup: SceneSetup
    data: Mapping[str, Any]  # the trajectory's arrays
    frames: dict[str, SE3]  # the task frames the scene was moved to
    world: mujoco.MjModel
    physics: mujoco.MjModel  # the world without the modules' visual geoms: the plant's
    t: np.ndarray  # (T,) the trajectory's times [s]
    position: np.ndarray  # (T, 3) positions [m], the pressing offset into the surface in
    signals: dict[str, Any]  # "grip", "contact": (T,) each
    force: float  # pressing force [N] (0: no pressing)
    contact: ContactPlan | None
    arm: ControlModel
    q_rest: np.ndarray  # (n,) initial arm configuration [rad]
    wrench: np.ndarray | None  # the scene's task wrench while pressing, else None
    collides: CollisionCheck
    dt: float  # control period [s]

    def reference(self, law: TimeLaw) -> TaskReference:
        """The task reference timed by ``law``."""
        return _reference(law, self.t, self.position, self.data["quaternion"], self.dt,
                          self.signals, self.arm, self.contact)  # fmt: skip


@dataclass(frozen=True)
class _Schedule:
    """The timing that runs: the time law, its reference, the start-up plan and the re-timing
    (``{"factor", "limit"}``); ``preferred`` is the ranked start configuration, if any."""

    law: TimeLaw
    reference: TaskReference
    start: StartPlan
    retime: dict[str, Any]
    preferred: np.ndarray | None


def _set_up(
    assembly: Assembly, trajectory: Any, scene: str | Path | SceneSetup | None, opts: RunOptions
) -> tuple[_Task, TimeLaw, TaskReference]:
    """The scene moved to the task frames, the pressing planned, the arm model and the
    reference on the law that was asked for (the trajectory's own timing by default)."""
    setup = scene if isinstance(scene, SceneSetup) else SceneSetup.load(scene)
    data = trajectory_arrays(trajectory)
    frames = (
        dict(opts.frames) if opts.frames is not None else (trajectory_frames(data) or setup.frames)
    )
    world = build_world(assembly, setup, frames)
    # the plant steps the world without its visual geoms: the same states bit for bit (they
    # take no part in the physics), ~1.7 us less per door control period (4 MuJoCo steps)
    physics = build_world(assembly, setup, frames, visual=False)
    dt = opts.plant.control_period
    position, signals, force, contact = _pressing(assembly, setup, world, data, opts)
    if "covariance" in data:  # the task model's tube, re-timed with the task: the path bar
        signals[_TUBE] = tube_radius(data["covariance"])
    t = np.asarray(data["t"], dtype=float)
    law = opts.time_law or TimeLaw.uniform(float(t[-1] - t[0]))
    arm = ControlModel.from_assembly(
        assembly, setup.base_pose, opts.payload_error, opts.friction_error, opts.plant.payload_mass
    )
    q_rest = np.zeros(arm.n) if opts.q_rest is None else np.asarray(opts.q_rest, dtype=float)
    if q_rest.shape != (arm.n,):
        raise ControlError(f"q_rest has {q_rest.size} entries; the arm has {arm.n} joints")
    wrench = setup.wrench if force > 0 else None
    bodies = setup.raw.get("scene", {}).get("collision_bodies")
    exclude = (setup.object_name,) if setup.object_name else ()
    collides = CollisionCheck(world, assembly, bodies, exclude)
    task = _Task(setup, data, frames, world, physics, t, position, signals, force, contact, arm,
                 q_rest, wrench, collides, dt)  # fmt: skip
    return task, law, task.reference(law)


def _pressing(
    assembly: Assembly,
    setup: SceneSetup,
    world: mujoco.MjModel,
    data: Mapping[str, Any],
    opts: RunOptions,
) -> tuple[np.ndarray, dict[str, Any], float, ContactPlan | None]:
    """The reference positions ``(T, 3)`` [m] and signals with the pressing part offset into
    the surface, the pressing force [N] (0: none) and the contact plan (None: no pressing)."""
    position = np.asarray(data["position"], dtype=float)
    signals: dict[str, Any] = {}
    if "grip" in data:
        signals["grip"] = np.asarray(data["grip"], dtype=float)
    force = opts.press_force if opts.press_force is not None else float(setup.wrench[2])
    try:
        depth = press_depth(assembly, force) if force > 0 else 0.0
    except BackendError as exc:
        where = ("--press-force" if opts.press_force is not None
                 else f"{setup.folder}/task.toml: task.wrench[2]")  # fmt: skip
        raise BackendError(f"{where} = {force:g} N: {exc}") from None
    contact = None
    # a spring tool presses whenever the task asks for a force, at its preload too (depth 0)
    if force > 0 and spring_slide(assembly) is not None and setup.folder is not None:
        contact = plan_contact(world, position, data["quaternion"], depth)
        position, signals["contact"] = contact.position, contact.weight
    else:
        force = 0.0
    return position, signals, force, contact


def _schedule(task: _Task, law: TimeLaw, reference: TaskReference, opts: RunOptions) -> _Schedule:
    """The start-up plan for ``reference``; when it needs more than ``SPEED_MARGIN`` of a
    joint's velocity limit (and ``opts.retime``), the task stretched uniformly and planned
    again."""
    arm = task.arm
    preferred = None if law.q_start is None else law.q_start[arm.arm]

    def plan(ref: TaskReference, law: TimeLaw) -> StartPlan:
        return plan_start(arm, ref, task.q_rest, opts.gains, task.wrench, task.collides,
                          extra_seeds=opts.start_seeds, preferred=preferred,
                          ranked=law)  # fmt: skip

    start = plan(reference, law)
    retime: dict[str, Any] = {"factor": 1.0, "limit": ""}
    if opts.retime and start.chosen.speed_ratio > SPEED_MARGIN:
        # too fast for the joints' velocity limits: stretch the task uniformly in time
        factor = start.chosen.speed_ratio / SPEED_MARGIN
        joint = arm.names[start.chosen.speed_joint]
        retime = {
            "factor": factor,
            "limit": f"velocity of joint {joint} needs {start.chosen.speed_ratio:.3f} of its "
            f"limit {arm.arm_velocity[start.chosen.speed_joint]:.4g} rad/s > {SPEED_MARGIN:g}: "
            f"task {factor:.3f}x slower",
        }
        law = law.stretched(factor)
        reference = task.reference(law)
        start = plan(reference, law)
    return _Schedule(law, reference, start, retime, preferred)


def _calibrated(
    task: _Task, assembly: Assembly, schedule: _Schedule, opts: RunOptions
) -> tuple[_Schedule, dict[str, float]]:
    """With ``opts.calibrate_press``, the press depth corrected for the contact's softness
    (one static hold at the planned start) and the reference moved by the correction; and
    ``run.json``'s ``press`` (depth and correction [mm], held force [N])."""
    press: dict[str, Any] = {"depth_mm": 0.0, "correction_mm": 0.0, "held_force_n": float("nan")}
    contact, wrench, quaternion = task.contact, task.wrench, task.data["quaternion"]
    if contact is None or wrench is None:
        return schedule, press
    press["depth_mm"] = contact.depth * 1e3
    # whether the pressing path reaches a surface at all (the workpiece may be elsewhere)
    press.update(target_n=task.force, touches=bool(np.max(contact.weight, initial=0.0) >= 0.999))
    if not opts.calibrate_press:
        return schedule, press
    extra, held = press_correction(task.physics, assembly, task.arm, opts.gains,
                                   schedule.reference, contact.depth, task.force, wrench,
                                   schedule.start.chosen.q_start)  # fmt: skip
    press.update(correction_mm=extra * 1e3, held_force_n=held)
    if extra != 0.0:
        moved = plan_contact(task.world, task.data["position"], quaternion, contact.depth + extra)
        reference = _reference(schedule.law, task.t, moved.position, quaternion, task.dt,
                               {**task.signals, "contact": moved.weight}, task.arm,
                               moved)  # fmt: skip
        schedule = dataclasses.replace(schedule, reference=reference)
    return schedule, press


def _outcome(
    task: _Task,
    assembly: Assembly,
    log: dict[str, np.ndarray],
    ctl: Controller,
    error: Exception | None,
) -> dict[str, Any]:
    """``run.json``'s robot, scene, fault and collision entries."""
    return {
        "sequence": assembly.sequence,
        "scene": task.setup.name,
        "backend": "sim",
        "fault": ctl.fault or ("" if error is None else f"{type(error).__name__}: {error}"),
        "collision_ticks": int(np.count_nonzero(log["collisions"])),
        "collision": _first_collision(log, task.collides),
    }


def _timing(task: _Task, schedule: _Schedule, opts: RunOptions) -> dict[str, Any]:
    """``run.json``'s task duration, time scale, time law and re-timing entries."""
    reference, start, preferred = schedule.reference, schedule.start, schedule.preferred
    return {
        "task_duration_s": reference.duration,
        "time_scale": reference.duration / float(task.t[-1] - task.t[0]),
        "time_law": {
            "source": schedule.law.source,
            "ranked_duration_s": None if opts.time_law is None else opts.time_law.duration,
            "from_ranked_start": preferred is not None
            and bool(np.abs(start.chosen.q_start - preferred).max() < 1e-2),
        },
        "retime": schedule.retime,
    }


def _phases(log: dict[str, np.ndarray], dt: float) -> dict[str, float]:
    """Time spent in each controller phase [s]."""
    return {p: float(np.sum(log["phase"] == i) * dt) for i, p in enumerate(PHASES)}


def _start_plan(start: StartPlan, ctl: Controller) -> dict[str, Any]:
    """``run.json``'s ``start_plan``: the branches rated and the one chosen."""
    return {
        "branches": start.branches,
        "q_start": start.chosen.q_start.round(5).tolist(),
        "torque_ratio": start.chosen.torque_ratio,
        "ranked_torque_ratio": start.chosen.ranked_torque_ratio,
        "feasible": start.chosen.feasible,
        "speed_ratio": start.chosen.speed_ratio,
        "ik_steps": ctl.ik_steps,
        "p2p_s": None if ctl.p2p is None else ctl.p2p.duration,
        "via": [w.round(5).tolist() for w in start.chosen.via],
    }


def _settings(opts: RunOptions, frames: Mapping[str, SE3]) -> dict[str, Any]:
    """``run.json``'s gains, model error, plant options and task frames."""
    plant = opts.plant
    return {
        "gains": opts.gains.as_dict(),
        "model_error": {
            "payload": opts.payload_error,
            "friction": opts.friction_error,
            "payload_mass_kg": plant.payload_mass,
        },
        "plant": {
            "quantization_rad": plant.quantization,
            "noise_q": plant.noise_q,
            "noise_qd": plant.noise_qd,
            "delay": plant.delay,
            "pulses": [repr(p) for p in plant.pulses],
        },
        "frames": {
            n: {"position": f.translation.tolist(), "quaternion": f.quaternion.tolist()}
            for n, f in frames.items()
        },
    }


def _add_task_outcome(task: _Task, log: dict[str, np.ndarray], metrics: dict[str, Any]) -> None:
    """The placement error of a pick-and-place into ``metrics``; the task's covariance tube
    into ``log``, when the trajectory has one.

    The target is where the object rested when the task began (the first tick of the
    reference), carried from the pick to the place frame: the scene puts it down touching
    its shelf and it settles into the contact (0.11 mm for the shipped cube) in the first
    milliseconds, as it settles on the place shelf at the end; its pose at the very first tick
    made that depth a placement error of every run."""
    frames, setup, data = task.frames, task.setup, task.data
    if "object_pose" in log and setup.object_name and {"pick", "place"} <= set(frames):
        rest = int(np.argmax(log["ref_index"] >= 0))  # 0 when the reference never began
        target = object_target(log["object_pose"][rest], frames["pick"], frames["place"])
        metrics["placement"] = placement_error(log["object_pose"][-1], target)
    if "covariance" in data:
        log["task_position"] = np.asarray(data["position"], dtype=float)
        log["task_covariance"] = np.asarray(data["covariance"], dtype=float)


def _reference(
    law: TimeLaw, t: np.ndarray, position: Any, quaternion: Any, dt: float,
    signals: dict[str, Any], arm: ControlModel, press: ContactPlan | None = None,
) -> TaskReference:  # fmt: skip
    """The task reference on the control grid, timed by ``law``.

    A ranked law (one with a joint path) is followed exactly in free space: the reference is
    the forward kinematics of the ranked joint path (the tool unloaded). Where the
    tool presses, the depth along the tool axis is the contact plan's (``(d, v)``,
    :meth:`ContactPlan.pressed` of ``press``: in full contact ``d`` follows the measured
    surface and holds the calibrated depth, ``v`` ramps it in and out) instead of the
    compression ``c`` synthesis held the spring tool at: the reference moves by ``d − v c``
    along the tool axis. The surface distance and the contact weight are re-timed by PCHIP
    (C1: linear interpolation between the trajectory's samples put kinks, and torque spikes,
    into the press transitions) and ``(d, v)`` computed on the run's grid, with the kink of
    ``min(s, touch)`` where the path reaches and leaves the depth rounded, and the depth
    ramped in, over what the joints' acceleration limits need
    (:mod:`flexauto.control.press_blend`).
    """
    if law.t.size == 2:  # uniform: the trajectory's own samples, stretched
        scale = law.duration / float(t[-1] - t[0])
        return TaskReference.from_arrays(t[0] + (t - t[0]) * scale, position, quaternion, dt,
                                         signals)  # fmt: skip
    extra = dict(signals)
    if press is not None and "contact" in signals:
        extra[_DISTANCE] = press.timing_distance(FAR)
    smooth = ("contact", _DISTANCE) if _DISTANCE in extra else ()
    grid, pos, quat, sig = law.apply(t, position, quaternion, extra, smooth=smooth)
    distance = sig.pop(_DISTANCE, None)
    q = law.joint_path(grid)
    if q is not None:
        poses = [arm.tcp_pose(qk[arm.arm]) for qk in q]
        pos = np.array([T.translation for T in poses])
        ranked = np.array([T.quaternion for T in poses])
        ranked[np.sum(ranked * quat, axis=1) < 0] *= -1
        quat = ranked
        if distance is not None and press is not None:
            axis = np.array([T.rotation[:, 2] for T in poses])  # (N, 3)
            held = _held_compression(arm, q, pos, axis)  # (N,)
            depth, ramp = pressed_on_grid(arm, press, grid, distance, q, held)
            pos = pos + (depth - ramp * held)[:, None] * axis
    return TaskReference.from_arrays(grid, pos, quat, dt, sig)


_DISTANCE = "_press_distance"  # the contact plan's surface distance, re-timed as a signal
_TUBE = "tube"  # the task model's tube radius [m], a signal re-timed with the task


def _held_compression(
    arm: ControlModel, q: np.ndarray, tcp: np.ndarray, axis: np.ndarray
) -> np.ndarray:
    """How far the ranked joint path ``q (N, nq)`` holds the tool compressed: the unloaded
    tcp ``tcp (N, 3)`` minus the tcp with the ranked tool joints, along ``axis (N, 3)`` [m]
    (the pen pressing with 20 N: 10 mm; 0 for a rigid tool).  # (N,)"""
    model, data, fid = arm.model, arm.model.createData(), arm.robot.tcp_frame
    out = np.empty(len(q))
    for k, qk in enumerate(q):
        # the joints' placements and the tcp frame's only (the same products as
        # framesForwardKinematics gives that frame, without the other frames)
        pin.forwardKinematics(model, data, np.asarray(qk, dtype=float))
        out[k] = (tcp[k] - pin.updateFramePlacement(model, data, fid).translation) @ axis[k]
    return out


def _first_collision(log: dict[str, np.ndarray], collides: CollisionCheck) -> str:
    """The first collision the rules find in the run (empty: none), with its time."""
    hits = np.flatnonzero(log["collisions"])
    if hits.size == 0:
        return ""
    k = int(hits[0])
    return f"{collides.verdict(log['q'][k])} at t={float(log['t'][k]):.3f} s"


def _finish_log(
    log: dict[str, np.ndarray], arm: ControlModel, reference: TaskReference
) -> dict[str, np.ndarray]:
    out = dict(log)
    idx = np.clip(out["ref_index"], 0, len(reference) - 1)
    out["ref_position"] = reference.p[idx]
    out["ref_quaternion"] = reference.quat[idx]
    out["contact"] = reference.signals.get("contact", np.zeros(len(reference)))[idx]
    out["contact"] = np.where(out["ref_index"] >= 0, out["contact"], 0.0)
    if _TUBE in reference.signals:
        out[_TUBE] = reference.signals[_TUBE][idx]  # (T,) [m] the task model's tube
    model, data, fid = arm.model, arm.model.createData(), arm.robot.tcp_frame
    pos, quat = np.empty((len(out["q"]), 3)), np.empty((len(out["q"]), 4))
    for k, q in enumerate(out["q"]):
        pin.forwardKinematics(model, data, arm.full_q(q[arm.arm]))
        M = pin.updateFramePlacement(model, data, fid)  # the tcp frame only
        pos[k] = M.translation
        h = pin.Quaternion(M.rotation)
        quat[k] = (h.w, h.x, h.y, h.z)
    out["tcp_position"] = pos
    quat_arr = quat
    # same hemisphere as the reference, for plots
    flip = np.sum(quat_arr * out["ref_quaternion"], axis=1) < 0
    quat_arr[flip] *= -1
    out["tcp_quaternion"] = quat_arr
    out["joint_names"] = np.array([info.name for info in arm.robot.assembly.joints])
    out["arm_index"] = arm.arm
    out["q_tool_nominal"] = arm.q_tool_nominal
    return out
