"""learn -> reproduce -> synthesize -> run, for one shipped scene.

Every stage writes its usual files into the scene's output folder, so each result can be
inspected (and each stage rerun) with the stage's own command.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flexauto.assembly.arm import arm_joint_mask
from flexauto.assembly.assembly import Assembly
from flexauto.control.reference import load_traj
from flexauto.control.run import RunOptions, run_task
from flexauto.control.time_law import ranked_time_law
from flexauto.demos.demoset import DemoSet
from flexauto.errors import SceneError
from flexauto.geometry import SE3, rot_z
from flexauto.modules.sets import ModuleSet
from flexauto.pbd.events import events_from_task
from flexauto.pbd.model import TaskModel
from flexauto.pipeline.learning import learn_scene, learning_notes
from flexauto.synthesis.closed_loop import ranked_law
from flexauto.synthesis.executor import make_executor
from flexauto.synthesis.feasibility import check_assembly
from flexauto.synthesis.pipeline import SynthesisResult, synthesize
from flexauto.synthesis.report import write_outputs
from flexauto.synthesis.task import SynthesisTask, read_task_toml, scenes_dir
from flexauto.viz.pbd_plots import plot_model, plot_trajectory
from flexauto.viz.run_record import save_run

__all__ = ["NEW_PICK_PLACE", "SceneOutcome", "run_chain"]

Say = Callable[[str], None]


def _pad(x: float, y: float, yaw_deg: float) -> SE3:
    return SE3(rot_z(np.deg2rad(yaw_deg)), np.array([x, y, 0.16]))  # pad on the 0.16 m shelves


# Two pick/place combinations inside the demonstrated region that no demonstration used.
NEW_PICK_PLACE: tuple[dict[str, SE3], ...] = (
    {"pick": _pad(0.37, -0.22, 15.0), "place": _pad(0.35, 0.19, 5.0)},
    {"pick": _pad(0.34, -0.21, -5.0), "place": _pad(0.36, 0.22, -10.0)},
)


@dataclass
class SceneOutcome:
    """What the chain produced for one scene (also written as files).

    ``notes``: what ``flexauto learn`` would report about the task model (its warnings and the
    leave-one-demonstration-out figures), and how the robot was chosen when not every
    situation it runs in could be included in the synthesis.
    """

    scene: str
    demonstrations: int
    components: int
    log_likelihood: float
    funnel: list[int]
    best: str | None
    task_time_s: float | None
    runs: dict[str, dict[str, Any]] = field(default_factory=dict)
    checks: dict[str, bool] = field(default_factory=dict)
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return dict(vars(self))


def _run_summary(metrics: dict[str, Any]) -> dict[str, Any]:
    keep = ("tracking", "pressing", "contact_force", "placement", "fault", "failure",
            "task_duration_s")  # fmt: skip
    out = {k: metrics[k] for k in keep if k in metrics}
    out["real_time_factor"] = metrics.get("timing", {}).get("real_time_factor")
    out["torque_above_limit"] = metrics.get("torque", {}).get("above_limit")
    return out


def run_chain(scene: str, out: Path, say: Say = print, workers: int | None = None) -> SceneOutcome:
    """Run the whole chain on the shipped scene ``scene`` into ``out``.

    Raises:
        SceneError: The scene does not exist.
    """
    t0 = time.perf_counter()
    folder = scenes_dir() / scene
    if not (folder / "task.toml").is_file():
        raise SceneError(f"scene {scene!r} not found under {scenes_dir()}")
    config = read_task_toml(folder / "task.toml")
    tool = config.get("task", {}).get("tool")
    out.mkdir(parents=True, exist_ok=True)

    demos, model, traj_path = _learn_and_reproduce(scene, folder, config, out, say)
    module_set = ModuleSet.load("lwa4p_paper", ee=tool)
    task = SynthesisTask.from_files(traj_path, folder / "task.toml")
    others = _reproduce_new(scene, model, config, out)
    contexts = {
        n: SynthesisTask.from_files(p, folder / "task.toml") for n, (_, p) in others.items()
    }
    result, how = _synthesize(task, contexts, module_set, workers)
    if how:
        say(f"  [{scene}] {how}")
    write_outputs(result, task, module_set, out / "synthesis")
    funnel = [result.raw_orderings, *[f.survived for f in result.funnel]]
    say(
        f"  [{scene}] synthesis funnel {' -> '.join(f'{n:,}' for n in funnel)}; best: "
        f"{result.best or 'none'}"
    )
    outcome = SceneOutcome(
        scene, len(demos.demos), model.n_components, float(model.gmm.log_likelihood),
        funnel, result.best,
        result.ranking[0].duration if result.ranking else None,
        notes=[*learning_notes(model), *([how] if how else [])],
    )  # fmt: skip
    if result.best is None:
        outcome.seconds = time.perf_counter() - t0
        return outcome
    assembly = Assembly.from_string(result.best, module_set.library)
    # Run on the schedule synthesis ranked, from its start (what synthesis ranks is what runs);
    # the new combinations start on the IK branch that synthesis verified for the shipped one.
    arrays = load_traj(traj_path)
    law, _ = ranked_time_law(out / "synthesis" / "best", arrays["t"], arrays["position"])
    arm = arm_joint_mask(assembly)
    q_start = law.q_start if law is not None and law.q_start is not None else None
    seeds = () if q_start is None else (tuple(float(v) for v in q_start[arm]),)
    run = run_task(assembly, traj_path, scene=scene, options=RunOptions(time_law=law))
    save_run(run, out / "run")
    outcome.runs["shipped"] = _run_summary(run.metrics)
    say(
        f"  [{scene}] ran the generated controller in the twin: "
        f"{_describe(outcome.runs['shipped'])}"
    )
    if others:
        _run_new_pick_place(scene, others, contexts, assembly, module_set, seeds, outcome, out, say)
    outcome.seconds = time.perf_counter() - t0
    return outcome


def _learn_and_reproduce(
    scene: str, folder: Path, config: dict[str, Any], out: Path, say: Say
) -> tuple[DemoSet, TaskModel, Path]:
    """Learn the scene's task model from its demonstrations and reproduce its task.

    Writes ``model.npz``, ``model.png``, ``traj.npz`` and ``traj.png`` into ``out``; returns
    the demonstrations, the model and the written trajectory file.
    """
    # the scene's files: the model learned from them by this code is cached (scene_cache)
    demos, model = learn_scene(folder / config.get("task", {}).get("demos", "demos"), cache=True)
    model.save(out / "model.npz")
    plot_model(model, out / "model.png")
    say(
        f"  [{scene}] learned {model.n_components} Gaussians from {len(demos.demos)} demonstrations"
    )
    for line in learning_notes(model):
        say(f"  [{scene}] {line}")
    frames_file = folder / config.get("task", {}).get("frames", "frames.json")
    duration = config.get("task", {}).get("duration")
    events = events_from_task(config.get("task", {}), str(folder / "task.toml"))
    traj = model.reproduce(frames_file, duration=duration, events=events)
    traj_path = traj.save(out / "traj.npz")
    plot_trajectory(model, traj, out / "traj.png")
    return demos, model, traj_path


def _synthesize(
    task: SynthesisTask,
    contexts: dict[str, SynthesisTask],
    module_set: ModuleSet,
    workers: int | None,
) -> tuple[SynthesisResult, str]:
    """The synthesis for ``task`` that also checks the other situations the robot will run.

    A robot ranked on the shipped frames alone can sit at the edge of its workspace there and
    miss the next situation by millimetres, so every assembly must also pass the kinematic +
    static and collision stages on each of ``contexts`` (the paper chooses the assembly "on the
    desired pick and place locations"). When none does, the module set cannot do them all
    with one robot: the ranking is on ``task`` alone and the others are checked in advance.

    Returns:
        The result, and a line saying how the robot was chosen ("" when no ``contexts``).
    """
    executor = make_executor("local", workers)
    result = synthesize(task, module_set, "time", executor, closed_loop=1, contexts=contexts)
    if not contexts:
        return result, ""
    names = ", ".join(contexts)
    if result.best is not None:
        return result, f"synthesized for the shipped frames and {names} together"
    why = sorted(r for _, r in result.eliminated.values() if r.startswith("context "))
    if not why:  # the shipped frames alone eliminated every assembly: nothing to fall back to
        return result, f"no assembly of {module_set.name} does the shipped frames"
    how = (
        f"no assembly of {module_set.name} does the shipped frames and {names} together "
        f"({len(why)} passed a stage on the shipped frames but not on another, e.g. "
        f"{why[0]}); synthesized for the shipped frames alone"
    )
    return synthesize(task, module_set, "time", executor, closed_loop=1), how


def _reproduce_new(
    scene: str, model: TaskModel, config: dict[str, Any], out: Path
) -> dict[str, tuple[dict[str, SE3], Path]]:
    """The never-demonstrated pick-and-place combinations, reproduced into ``new_<i>/traj.npz``
    (none for other scenes): name -> (frames, trajectory file)."""
    if scene != "pick_place":
        return {}
    duration = config.get("task", {}).get("duration")
    events = events_from_task(config.get("task", {}))
    return {
        f"new_{i}": (frames, model.reproduce(frames, duration=duration, events=events).save(
            out / f"new_{i}" / "traj.npz"))
        for i, frames in enumerate(NEW_PICK_PLACE, 1)
    }  # fmt: skip


def _run_new_pick_place(
    scene: str,
    others: dict[str, tuple[dict[str, SE3], Path]],
    contexts: dict[str, SynthesisTask],
    assembly: Assembly,
    module_set: ModuleSet,
    seeds: tuple[tuple[float, ...], ...],
    outcome: SceneOutcome,
    out: Path,
    say: Say,
) -> None:
    """Check, then run, the never-demonstrated pick-and-place combinations (``new_<i>/``).

    ``others``: name -> (frames, trajectory file); ``contexts``: name -> its task. Records each
    check in ``outcome.checks`` and each run in ``outcome.runs``.
    """
    for name, (frames, path) in others.items():
        report = check_assembly(assembly, module_set.library, contexts[name])
        outcome.checks[name] = report.feasible
        if not report.feasible:
            say(f"  [{scene}] {name}: checked in advance, NOT feasible; not run")
            continue
        assert report.trajectory is not None  # (feasible: the stages' law, as run runs it)
        law = ranked_law(report.trajectory, contexts[name])
        options = RunOptions(frames=frames, start_seeds=seeds, time_law=law)
        res = run_task(assembly, path, scene=scene, options=options)
        save_run(res, out / name / "run")
        outcome.runs[name] = _run_summary(res.metrics)
        say(
            f"  [{scene}] {name} (never demonstrated): checked, ran: "
            f"{_describe(outcome.runs[name])}"
        )


def _describe(run: dict[str, Any]) -> str:
    parts = []
    phase = run.get("pressing") or run.get("tracking")
    if phase:
        pe, oe = phase["position_error_mm"], phase["orientation_error_deg"]
        label = "pressing" if "pressing" in run else "tracking"
        parts.append(
            f"{label} error RMS {pe['rms']:.2f} mm / {oe['rms']:.2f} deg (max {pe['max']:.2f} mm)"
        )
    if run.get("contact_force"):
        cf = run["contact_force"]
        parts.append(
            f"contact force {cf['mean_n']:.1f} N "
            f"({cf['fraction_within']:.0%} within ±{cf['tolerance_n']:g} N)"
        )
    if run.get("placement"):
        pl = run["placement"]
        parts.append(
            f"object placed within {pl['position_error_mm']:.1f} mm / "
            f"{pl['angle_error_deg']:.1f} deg"
        )
    if run.get("failure"):  # flexauto run's verdict: the run did not do its task
        parts.insert(0, f"run FAILED ({run['failure']})")
    return ", ".join(parts) or "done"
