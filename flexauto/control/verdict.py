"""Whether a run did its task: :func:`run_failure` (``""`` when it did), one verdict for
``flexauto run`` (exit 3 otherwise), synthesis' closed-loop stage and ``flexauto validate``.

A run fails when, in this order:

- **fault**: a guard stopped the controller, or the plant faulted;
- **collision**: a measured configuration collides by the one rule set
  (:mod:`flexauto.backends.collision`: a pair the rules count deeper than
  ``TOUCH_TOLERANCE``, 1 mm), the verdict ``flexauto check`` gives a planned one. Touching
  (a counted pair overlapping less deeply) is not a failure, in the run as in ``check``: one
  depth rule, one constant, for planned and measured configurations. The run still records
  and prints every touch (``run.json`` ``touch``), and a failure for another reason names
  the touch beside it (what pressed on what, when, how deep);
- **torque**: a commanded torque above its limit (drives that close their own position
  loop, CAN modes 7 and 8, never get the controller's torque: there the torque and
  saturation rules judge the torque the drives report they applied, ``run.json``
  ``torque.judged`` ``"applied"``, and are not applied where none is reported, ``"none"``,
  with ``torque.source`` saying why: :func:`~flexauto.control.metrics.run_metrics`);
- **saturation**: a joint's torque held at its limit for ``SATURATION_TIME`` or longer
  while tracking: the controller's command is clipped, so the arm is not following the task
  (a blocked arm: every joint, for the whole task). Transients clip for a few ticks (the
  generated wipe world: up to 44 ms);
- **unfinished**: the tcp farther than ``TRACKING_LIMIT`` from the task's last pose at the
  run's end (after the settling time): the task did not get where it ends. The bar is the
  10 mm ``flexauto validate`` puts on a placed object, ten times the 1 mm largest error
  synthesis' closed-loop stage ranks a nominal twin run on (``closed_loop.
  DEFAULT_TOLERANCE``), so a run the stage accepts is ok here and one that fails here the
  stage eliminates with this reason. Not the largest error along the way: a transit the
  arm cannot follow exactly near its workspace's edge strays 14-25 mm from its reference and
  still places the cube within 1 mm (``validate --scene pick_place --seed 5``), and a force
  pulse pushes the tcp off for a moment; a blocked arm is what the rules above catch.

Measured (``flexauto run``, MuJoCo twin): the shipped door and pick-and-place runs and the
generated wipe world touch nothing (no counted pair overlaps at any tick), hold a torque
limit for at most 44 ms while tracking and end within 0.01 mm of the last pose.

Why touching is no failure (the rule until 2026-12-15 failed a counted touch at any depth,
for one tick, so a candidate ``check`` passed could fail its run by grazing): in the
generated wipe world (``tests/worlds.py``) with a 6 cm box set beside the best's ranked path
so that the planned path overlaps it 0.30 mm for 0.12 s (``check``: ok), the run grazes it
0.05 mm deep for 0.09 s and tracks as without the box (0.17 vs 0.15 mm RMS, no torque
held); with the box at ``check``'s limit (0.95 mm planned, 0.19 s) the run touches 0.19 mm
for 0.15 s, holds a torque for 14 ms, and its 1.55 mm largest error is what the closed-loop
stage eliminates it for. An arm that presses on a body is caught by what the pressing does:
the blocked wipe arm (the box in its forearm's way, 0.48 mm deep for 4.7 s) holds its
torque limits for 4.4 s and ends 159 mm off; the best run on its ranked law into a post
the ranking avoids (0.41 mm, 1.5 s) holds one for 1.8 s and ends 42 mm off. A time
allowance for touching was rejected: a graze's duration scales with the timing (the same
overlap lasts twice as long at half the speed), which ``check`` (joint path, no time)
cannot apply, and soft contacts make a run's depth a force, not the overlap ``check`` sees
(0.30 mm planned, 0.05 mm run).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["SATURATION_TIME", "TRACKING_LIMIT", "run_failure", "touch_summary"]

SATURATION_TIME = 0.2  # [s]: a joint at its torque limit this long while tracking fails
TRACKING_LIMIT = 10e-3  # [m]: a tcp farther than this from the last pose at the end fails


def run_failure(metrics: Mapping[str, Any]) -> str:
    """Why the run with ``run.json`` content ``metrics`` did not do its task, in one line
    (empty: it did). Entries an older ``run.json`` lacks count as passed."""
    m = metrics
    if m.get("fault"):
        return str(m["fault"])
    if m.get("collision_ticks"):
        return str(m.get("collision") or "the arm collides")
    return _with_touch(_failure(m), m.get("touch") or {})


def _failure(m: Mapping[str, Any]) -> str:
    """:func:`run_failure` past faults and collisions, without the touch."""
    torque = m.get("torque", {})
    if torque.get("above_limit"):
        return "a torque above its limit"
    held = torque.get("held_at_limit") or {}
    if held.get("longest_s", 0.0) >= SATURATION_TIME - 1e-9:
        return (
            f"torque saturated: {held['joint']} at its limit for {held['longest_s']:.2f} s "
            f"from t={held['from_s']:.3f} s while tracking (>= {SATURATION_TIME:g} s: the arm "
            "does not follow the task)"
        )
    error = m.get("tracking", {}).get("final_position_error_mm")
    if error is not None and np.isfinite(error) and error > TRACKING_LIMIT * 1e3:
        return (
            f"unfinished: the tcp ended {error:.1f} mm from the task's last pose "
            f"(> {TRACKING_LIMIT * 1e3:g} mm)"
        )
    return ""


def _with_touch(failure: str, touch: Mapping[str, Any]) -> str:
    """``failure`` with the run's touch beside it (what pressed on what); empty stays empty."""
    if not failure or not touch.get("ticks"):
        return failure
    return f"{failure}; touching: {touch['text']}"


def touch_summary(t: npt.ArrayLike, depth: npt.ArrayLike, what: list[str]) -> dict[str, Any]:
    """``run.json``'s ``touch``: the ticks where a counted pair overlaps at any depth (a
    record: only deeper than ``TOUCH_TOLERANCE`` is it a collision).

    Args:
        t: Tick times [s].  # (T,)
        depth: Deepest counted contact per tick [m] (0: none).  # (T,)
        what: Per tick, what touches what (empty: nothing).  # (T,)

    Returns:
        ``{"ticks", "first", "from_s", "deepest_mm", "deepest", "deepest_at_s", "text"}``:
        ``text`` says in one line what touched what first, when, how long and how deep.
    """
    t, depth = np.asarray(t, dtype=float), np.asarray(depth, dtype=float)
    hits = np.flatnonzero(depth > 0.0)
    if hits.size == 0:
        return {"ticks": 0, "text": ""}
    k0, kd = int(hits[0]), int(np.argmax(depth))
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    text = (
        f"{what[k0]} from t={t[k0]:.3f} s, {hits.size * dt:.2f} s in contact, up to "
        f"{depth[kd] * 1e3:.2f} mm deep"
    )
    if what[kd] != what[k0]:
        text += f" ({what[kd]} at t={t[kd]:.3f} s)"
    return {
        "ticks": int(hits.size),
        "first": what[k0],
        "from_s": float(t[k0]),
        "deepest_mm": float(depth[kd] * 1e3),
        "deepest": what[kd],
        "deepest_at_s": float(t[kd]),
        "text": text,
    }
