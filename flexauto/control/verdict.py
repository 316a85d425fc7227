"""Whether a run did its task: :func:`run_failure` (``""`` when it did), one verdict for
``flexauto run`` (exit 3 otherwise), synthesis' closed-loop stage and ``flexauto validate``.

A run fails when, in this order:

- **fault**: a guard stopped the controller, or the plant faulted;
- **collision**: a measured configuration collides by the one rule set
  (:mod:`flexauto.backends.collision`: deeper than ``TOUCH_TOLERANCE``, 1 mm), the verdict
  ``flexauto check`` gives a planned one;
- **touch**: the arm touches a scene collision body or itself at any depth. The planning
  tolerance is for configurations nobody simulated; a run's physics has soft contacts, which
  hold an arm pushing against a body about 0.5 mm deep, so in a run a contact of a pair the
  rules count is the arm pressing on something. The pairs are the rule set's: the tool's tip
  on the workpiece within its spring's travel is the task, and the task's manipulated object
  is not a scene body (the gripper holds it);
- **torque**: a commanded torque above its limit;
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
limit for at most 44 ms while tracking and end within 0.01 mm of the last pose; a wipe run
with a box in its forearm's way touches it 0.48 mm deep for 4.7 s and holds its torque
limits for 4.4 s.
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
    touch = m.get("touch") or {}
    if touch.get("ticks"):
        return f"touch: {touch['text']}"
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


def touch_summary(t: npt.ArrayLike, depth: npt.ArrayLike, what: list[str]) -> dict[str, Any]:
    """``run.json``'s ``touch``: the ticks where a counted pair overlaps at any depth.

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
