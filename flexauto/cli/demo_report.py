"""The ``report.md`` of ``flexauto demo``: per scene what was learned, chosen and run, the runs
as one table a person reads (the figures ``run.json`` holds), and the pictures."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from flexauto.pipeline.chain import SceneOutcome

__all__ = ["demo_report", "run_table"]

_HEAD = (
    "| run | verdict | task [s] | tracking RMS / max [mm] | orientation RMS [deg] "
    "| pressing RMS [mm] | contact force [N] | placement [mm / deg] | real time |"
)


def _num(value: Any, fmt: str) -> str:
    return "-" if value is None else format(float(value), fmt)


def _verdict(run: dict[str, Any]) -> str:
    why = run.get("fault") or run.get("failure")
    if why:
        return f"FAILED: {why}".replace("|", "/")
    return "ok (torque above its limit)" if run.get("torque_above_limit") else "ok"


def _force(run: dict[str, Any]) -> str:
    f = run.get("contact_force")
    if not f:
        return "-"
    return (
        f"{f['mean_n']:.1f} ({f['min_n']:.1f}-{f['max_n']:.1f}); "
        f"{100 * f['fraction_within']:.0f} % within {f['target_n']:g} ± {f['tolerance_n']:g}"
    )


def _row(name: str, run: dict[str, Any]) -> str:
    track = run.get("tracking", {})
    pos, rot = track.get("position_error_mm", {}), track.get("orientation_error_deg", {})
    press = run.get("pressing", {}).get("position_error_mm", {})
    place = run.get("placement")
    placed = f"{place['position_error_mm']:.2f} / {place['angle_error_deg']:.2f}" if place else "-"
    rtf = run.get("real_time_factor")
    cells = [
        f"`{name}`",
        _verdict(run),
        _num(run.get("task_duration_s"), ".2f"),
        f"{_num(pos.get('rms'), '.3f')} / {_num(pos.get('max'), '.3f')}",
        _num(rot.get("rms"), ".3f"),
        _num(press.get("rms"), ".3f"),
        _force(run),
        placed,
        "-" if rtf is None else f"{rtf:.1f}x",
    ]
    return "| " + " | ".join(cells) + " |"


def run_table(runs: dict[str, dict[str, Any]]) -> list[str]:
    """Markdown lines: one row per twin run (``run.json``'s figures), ``-`` where a figure
    does not apply (no pressing in pick-and-place, no placement at the door)."""
    if not runs:
        return []
    sep = "|" + "---|" * _HEAD.count(" | ") + "---|"
    return [_HEAD, sep, *(_row(name, run) for name, run in runs.items())]


def _pictures(o: SceneOutcome, out: Path) -> list[str]:
    names = [("task model", "model.png"), ("trajectory", "traj.png")]
    names += [("synthesis funnel", "synthesis/funnel.png"), ("tracking", "run/tracking.png")]
    names += [(f"tracking {n}", f"{n}/run/tracking.png") for n in o.runs if n != "shipped"]
    shown = [f"![{label}]({o.scene}/{p})" for label, p in names if (out / o.scene / p).is_file()]
    return [" ".join(shown)] if shown else []


def demo_report(outcomes: list[SceneOutcome], seconds: float, out: Path) -> str:
    """The demo's ``report.md`` for the scenes written under ``out``."""
    lines = [
        "# flexauto demo",
        "",
        f"Both stages of the paper's pipeline on the shipped scenes ({seconds:.1f} s in all).",
        "",
    ]
    for o in outcomes:
        lines += [
            f"## {o.scene}",
            "",
            f"- demonstrations: {o.demonstrations}, Gaussians: {o.components} "
            f"(log-likelihood {o.log_likelihood:.1f})",
            f"- synthesis funnel: {' -> '.join(f'{n:,}' for n in o.funnel)}",
            f"- chosen assembly: `{o.best}`" if o.best else "- no feasible assembly",
        ]
        if o.task_time_s is not None:
            lines.append(f"- time of the task (time-optimal scaling): {o.task_time_s:.2f} s")
        for name, ok in o.checks.items():
            lines.append(f"- checked in advance `{name}`: {'feasible' if ok else 'NOT feasible'}")
        lines += [f"- {note}" for note in o.notes]  # learn's report, how the robot was chosen
        table = run_table(o.runs)
        lines += (
            ["", "Runs of the generated controller in the MuJoCo twin:", "", *table]
            if table
            else []
        )
        lines += ["", *_pictures(o, out), ""]
        lines += [
            f"Files: `{o.scene}/` (model.npz, traj.npz, synthesis/report.md, "
            "synthesis/best/, run/run.json, run/log.npz)",
            "",
        ]
    return "\n".join(lines)
