"""What ``flexauto run`` prints: the run's figures from ``run.json``'s metrics, the verdict
line's path figure and the ``--disturb`` pulses that were never applied."""

from __future__ import annotations

from typing import Any

__all__ = ["path_note", "print_run", "say_unapplied_pulses"]


def path_note(m: dict[str, Any]) -> str:
    """The verdict line's path figure: the tick nearest its bar, or why none was judged."""
    path = m.get("path") or {}
    if str(m.get("failure", "")).startswith("off the path"):
        return ""  # the failure says it
    if not path.get("judged"):
        return f" (path not judged: {path['why']})" if path.get("why") else ""
    return (
        f" (path: {path['worst_error_mm']:.2f} mm off at t={path['worst_at_s']:.3f} s, "
        f"{path['worst_ratio']:.2f} of its bar {path['worst_bar_mm']:.1f} mm)"
    )


def say_unapplied_pulses(texts: list[str], pulses: Any, m: dict[str, Any]) -> None:
    """A ``--disturb`` pulse that starts after the run's last tracking or holding tick was
    never applied (its time is known only once the time law is): said, not hidden."""
    phases = m.get("phases_s") or {}
    end = float(phases.get("track", 0.0)) + float(phases.get("hold", 0.0))
    for text, pulse in zip(texts, pulses, strict=True):
        if pulse.start >= end:
            print(
                f"warning: --disturb {text} starts at task time {pulse.start:g} s, after the "
                f"run's end ({end:.3f} s of task and hold): it was never applied"
            )


def print_run(m: dict[str, Any]) -> None:
    """The run's figures from ``run.json``'s metrics ``m``, a line each."""
    tr = m["tracking"]
    print(
        f"robot {m['sequence']} in scene {m['scene']}: task {m['task_duration_s']:.2f} s "
        f"(time scale {m['time_scale']:.2f}), start-up {m['phases_s']['p2p']:.2f} s"
    )
    tl = m["time_law"]
    if tl["ranked_duration_s"] is not None:
        start = "from the ranked start" if tl["from_ranked_start"] else "NOT from the ranked start"
        print(f"timing: the ranked time law ({tl['ranked_duration_s']:.2f} s), {start}")
    if m["retime"]["limit"]:
        print(f"slower than ranked/planned: {m['retime']['limit']}")
    if m["collision"]:
        print(f"collision: {m['collision']}")
    if m.get("touch", {}).get("ticks"):  # a record: only deeper than 1 mm is a collision
        from flexauto.backends.collision import TOUCH_TOLERANCE

        within = "" if m["collision"] else (
            f" (touching: under the rule set's {TOUCH_TOLERANCE * 1e3:g} mm, no collision)"
        )  # fmt: skip
        print(f"touch: {m['touch']['text']}{within}")
    print(f"tracking: position RMS {tr['position_error_mm']['rms']:.3f} mm, max "
          f"{tr['position_error_mm']['max']:.3f} mm; orientation RMS "
          f"{tr['orientation_error_deg']['rms']:.3f} deg")  # fmt: skip
    if "contact_force" in m:
        cf = m["contact_force"]
        print(f"pressing: force {cf['mean_n']:.1f} N (min {cf['min_n']:.1f}, max "
              f"{cf['max_n']:.1f}), {100 * cf['fraction_within']:.1f} % within "
              f"{cf['target_n']:g} +- {cf['tolerance_n']:g} N")  # fmt: skip
    elif m.get("press", {}).get("touches") is False:
        print(
            f"pressing: none: the task presses {m['press']['target_n']:g} N, but its path "
            "never reaches a surface along the tool axis (is the workpiece elsewhere?)"
        )
    if "placement" in m:
        pl = m["placement"]
        print(f"placement: {pl['position_error_mm']:.2f} mm, {pl['angle_error_deg']:.2f} deg")
    ratio = max(m["torque"]["peak_over_limit"])
    free = sum(v is None or v == float("inf") for v in m["torque"].get("limit_nm", ()))
    if free:
        n = len(m["torque"]["limit_nm"])
        judged = f"peak torque {100 * ratio:.0f} % of limit" if free < n else "peak torque"
        print(f"{judged} ({free} of {n} joints have no torque limit: not judged); tick median "
              f"{m['timing']['tick_us_median']:.0f} us, p99 {m['timing']['tick_us_p99']:.0f} "
              f"us; loop {m['timing']['real_time_factor']:.1f}x real time, whole run "
              f"{m['timing']['run_real_time_factor']:.1f}x")  # fmt: skip
        return
    print(f"peak torque {100 * ratio:.0f} % of limit; tick median "
          f"{m['timing']['tick_us_median']:.0f} us, p99 {m['timing']['tick_us_p99']:.0f} us; "
          f"loop {m['timing']['real_time_factor']:.1f}x real time, whole run "
          f"{m['timing']['run_real_time_factor']:.1f}x")  # fmt: skip
