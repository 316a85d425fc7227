"""Validation runs: N random new task contexts through reproduce -> check -> run.

The task model is learned once from the scene's demonstrations, as ``flexauto learn`` does
(:mod:`flexauto.pipeline.learning`; its warnings and held-out figures are the report's
``notes``); each context moves the task frames to a random pose inside the demonstrated
region (the door: its shipped pose ± 2 cm and ± 5° of yaw; pick and place: pick and place
pads anywhere in the box spanned by the demonstrated pads, yaw within the demonstrated
range), reproduces the trajectory, checks it on the fixed assembly
(:func:`flexauto.synthesis.check_assembly`: kinematics, statics, collisions with the scene
moved to the context's frames, time scaling and the dynamics replay, as ``flexauto check``)
and runs it on the twin as ``flexauto run`` would: on the time law the stages rank for this
context (``run``'s default ``--timing ranked``, "ranked now for this task").

A context succeeds when the check passes and the run is ok by the one verdict of ``run``
(:func:`flexauto.control.verdict.run_failure`: no guard trip, arm collision, torque above or
held at its limit, the path within its bar, the last pose reached, and the task's outcome
within its bar: pressing RMS <= 1 mm with >= 90 % of the force within the task's ± 5 N (door:
20 N), or the object placed within 10 mm and 5° (pick and place)). ``run`` refuses a robot
the check eliminates (exit 3), so such a context fails; the twin still runs it, on the
trajectory's own timing (``run --timing task``), and ``twin_ok`` records whether that run
was ok: ``check_agrees`` (the check's verdict equals the twin's) says where the check is
conservative (it refuses, the twin does the task) or optimistic (it passes, the twin fails).
A context the run cannot start (no start-up IK) is a failed context.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.backends.scene import SceneSetup
from flexauto.control.run import RunOptions, run_task
from flexauto.demos.io import read_frames_json
from flexauto.errors import ControlError, FlexautoError
from flexauto.geometry import SE3, rot_z
from flexauto.modules.library import ModuleLibrary
from flexauto.pbd.events import TaskEvent, events_from_task
from flexauto.pbd.model import TaskModel
from flexauto.pipeline.learning import learn_scene, learning_notes
from flexauto.pipeline.validation_report import ContextResult, ValidationReport
from flexauto.synthesis.closed_loop import ranked_law
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.task import SynthesisTask

__all__ = ["ContextResult", "ValidationReport", "sample_contexts", "validate_scene"]

DEFAULT_ROBOTS = {
    "pen": "base,pb145,link350,pb145,link350,pb115,pen",
    "gripper": "base,pb145,link350,pb145,link350,pb115,gripper",
}


def _frames_doc(frames: dict[str, SE3]) -> dict[str, dict[str, list[float]]]:
    return {
        n: {"position": f.translation.tolist(), "quaternion": f.quaternion.tolist()}
        for n, f in frames.items()
    }


def _yaw(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


def sample_contexts(setup: SceneSetup, n: int, seed: int = 0) -> list[dict[str, SE3]]:
    """``n`` random frame sets inside the demonstrated region of ``setup``'s task: each
    frame's position in the box of its demonstrated positions (height: the production
    frame's, pads stay on their shelf) and its yaw in the demonstrated range, turned about
    the vertical from the production frame's own tilt (a tilted plate keeps its tilt)."""
    rng = np.random.default_rng(seed)
    assert setup.folder is not None
    demo_frames = []
    for path in sorted((setup.folder / "demos").glob("*.frames.json")):
        demo_frames.append(read_frames_json(path))
    names = sorted(setup.frames)
    out = []
    for _ in range(n):
        frames = {}
        for name in names:
            seen = [d[name] for d in demo_frames if name in d]
            pos = np.array([f.translation for f in seen])
            yaws = np.array([_yaw(f.rotation) for f in seen])
            base = setup.frames[name]
            if len(seen) < 2 or np.ptp(pos, axis=0).max() < 1e-3:  # one demonstrated pose
                p = base.translation + rng.uniform(-0.02, 0.02, 3)
                yaw = _yaw(base.rotation) + np.deg2rad(rng.uniform(-5.0, 5.0))
            else:
                p = rng.uniform(pos.min(0), pos.max(0))
                p[2] = base.translation[2]  # pads stay on their shelf
                yaw = rng.uniform(yaws.min(), yaws.max())
            # the production frame's tilt: its rotation with its own yaw turned away; a frame
            # turned about the vertical only is rot_z(yaw) exactly (the product is I to 1 ulp)
            tilt = rot_z(-_yaw(base.rotation)) @ base.rotation
            flat = np.allclose(tilt, np.eye(3), rtol=0.0, atol=1e-12)
            frames[name] = SE3(rot_z(yaw) if flat else rot_z(yaw) @ tilt, p)
        out.append(frames)
    return out


def _run_context(job: dict[str, Any]) -> ContextResult:
    """Check and run one context (a process-pool / ray task; plain data in, plain data out)."""
    root, repair = job.get("library") or (None, False)
    library = ModuleLibrary.load(root, repair=repair) if root else ModuleLibrary.from_folder()
    assembly = Assembly.from_string(job["sequence"], library)
    frames = {
        n: SE3.from_pos_quat(f["position"], f["quaternion"]) for n, f in job["frames"].items()
    }
    with tempfile.TemporaryDirectory() as tmp:
        traj_path = Path(tmp) / "traj.npz"
        np.savez(traj_path, **job["traj"])
        task = SynthesisTask.from_files(traj_path, Path(job["scene_folder"]) / "task.toml")
        report = check_assembly(assembly, library, task)
    check_note, law, timing = "", None, "ranked"
    if report.feasible:  # what `flexauto run` runs: the law the stages rank for this context
        assert report.trajectory is not None
        law = ranked_law(report.trajectory, task)
    else:
        # `run` would refuse (exit 3): the twin runs the trajectory's own timing to show
        # whether the check's verdict (its collision stage moves the scene to the context's
        # frames, the trajectory's frames_json) is the twin's
        bad = [p.problem for p in report.poses if p.problem]
        why = report.branch or report.collision or (bad[0] if bad else "") or report.timing
        check_note, timing = "check: " + (why or "no"), "task"
    try:
        result = run_task(assembly, job["traj"], scene=job["scene_folder"],
                          options=RunOptions(frames=frames, settle=1.0, time_law=law))  # fmt: skip
    except FlexautoError as exc:  # e.g. no start-up IK for a context's first pose
        reason = f"run: {exc}" + (f"; {check_note}" if check_note else "")
        return ContextResult(
            job["index"], job["frames"], report.feasible, False, reason, {}, timing, False
        )
    m = result.metrics
    figures = {
        "rms_mm": m["tracking"]["position_error_mm"]["rms"],
        "max_mm": m["tracking"]["position_error_mm"]["max"],
        "orientation_rms_deg": m["tracking"]["orientation_error_deg"]["rms"],
    }
    ok, reason = result.ok, result.failure  # the one verdict: task outcome bars included
    if "pressing" in m:
        figures["pressing_rms_mm"] = m["pressing"]["position_error_mm"]["rms"]
        figures["force_within"] = m["contact_force"]["fraction_within"]
    if "placement" in m:
        figures["placement_mm"] = m["placement"]["position_error_mm"]
        figures["placement_deg"] = m["placement"]["angle_error_deg"]
    twin_ok = ok
    if check_note:
        twin = f"the twin at the task's own timing: {reason or 'ok'}"
        reason, ok = f"{check_note}; {twin}", False
    return ContextResult(
        job["index"], job["frames"], report.feasible, ok, reason, figures, timing, twin_ok
    )


def _job(
    index: int,
    frames: dict[str, SE3],
    model: TaskModel,
    sequence: str,
    folder: Path,
    library: tuple[str, bool] | None = None,
    events: tuple[TaskEvent, ...] = (),
) -> dict[str, Any]:
    """One context as plain data: its frames and reproduced trajectory (through the task's
    ``events``; picklable)."""
    traj = model.reproduce(frames, events=events)
    arrays: dict[str, Any] = {"t": traj.t, "position": traj.position,
                              "quaternion": traj.quaternion, "covariance": traj.covariance,
                              "frames_json": np.array(traj.frames_json)}  # fmt: skip
    arrays.update(traj.extras)
    return {"index": index, "frames": _frames_doc(frames), "traj": arrays,
            "sequence": sequence, "scene_folder": str(folder), "library": library}  # fmt: skip


def _map_contexts(
    jobs: list[dict[str, Any]], executor: str, workers: int
) -> Iterator[ContextResult]:
    """Run the jobs on ray, a local process pool, or (``workers <= 1``) in this process."""
    if executor == "ray":
        try:
            import ray
        except ImportError:
            raise ControlError(
                "--executor ray needs the ray extra: pip install flexauto[ray]"
            ) from None
        remote = ray.remote(_run_context)
        yield from ray.get([remote.remote(j) for j in jobs])
    elif workers <= 1:
        yield from map(_run_context, jobs)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            yield from pool.map(_run_context, jobs)


def validate_scene(
    scene: str,
    contexts: int,
    sequence: str | None = None,
    executor: str = "local",
    workers: int = 2,
    seed: int = 0,
    progress: Callable[[ContextResult], None] | None = None,
    library: tuple[str, bool] | None = None,
) -> ValidationReport:
    """Validate one assembly on ``contexts`` random new situations of ``scene``.

    Args:
        scene: Shipped scene name or folder (with ``demos/`` and ``task.toml``).
        contexts: Number of contexts.
        sequence: Assembly string (default: the 6-DOF paper arm with the scene's tool).
        executor: ``local`` (process pool) or ``ray`` (optional extra).
        workers: Processes of the local pool (1: in this process).
        seed: Seed of the context sampler.
        progress: Called with each finished context.
        library: The module library of ``sequence`` as (root, repair inertia), as a robot
            folder names it (default: the shipped fragments).

    Raises:
        ControlError: Bad arguments, or ray requested but not installed.
    """
    if contexts < 1:
        raise ControlError(f"--contexts {contexts}: need at least one context")
    if executor not in ("local", "ray"):
        raise ControlError(f"--executor {executor!r}: choose local or ray")
    setup = SceneSetup.load(scene)
    assert setup.folder is not None
    sequence = sequence or DEFAULT_ROBOTS.get(setup.tool, DEFAULT_ROBOTS["pen"])
    _, model = learn_scene(setup.folder / "demos")  # as `flexauto learn` does
    events = events_from_task(setup.raw.get("task", {}), str(setup.folder / "task.toml"))
    jobs = [
        _job(i, frames, model, sequence, setup.folder, library, events)
        for i, frames in enumerate(sample_contexts(setup, contexts, seed))
    ]
    results: list[ContextResult] = []
    for res in _map_contexts(jobs, executor, workers):
        results.append(res)
        if progress:
            progress(res)
    return ValidationReport(setup.name, sequence, tuple(results), tuple(learning_notes(model)))
