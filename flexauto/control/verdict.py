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
- **off the path**: somewhere along the task the tcp strayed from its reference farther
  than the task's path bar there (``run.json`` ``path``, :func:`path_summary`): the
  ``TRACKING_LIMIT`` a run may end off its last pose plus ``PATH_SIGMAS`` standard deviations
  of the task model's tube there (the reproduced trajectory's position covariance, its
  largest axis): where the demonstrations agree the bar is near 10 mm, where they spread
  (a transit) it widens with them. Without a tube (a
  trajectory written without ``covariance``) the path is not judged, and ``path`` says so;
- **task outcome**: what the task was for, measured in the twin, outside its bar: an object
  placed farther than ``PLACEMENT_LIMIT`` (10 mm) or ``PLACEMENT_ANGLE`` (5 deg) from its
  target (``run.json`` ``placement``), or a pressing whose tcp error RMS exceeds
  ``PRESS_LIMIT`` (1 mm) or whose force is within the task's tolerance for less than
  ``FORCE_WITHIN`` (90 %) of the pressing ticks (``pressing``, ``contact_force``). These were
  ``flexauto validate``'s own bars until 2026-12-15, applied after this verdict: a pick-and-
  place run on the trajectory's own timing (``run --timing task``, 6.5x slower than the
  joints allow) let the cube slide 13 mm down the grip and topple, 68 mm / 90 deg off, and
  ``run`` said "run ok" where ``validate`` failed the same run;
- **unfinished**: the tcp farther than ``TRACKING_LIMIT`` from the task's last pose at the
  run's end (after the settling time): the task did not get where it ends. The bar is the
  10 mm ``flexauto validate`` puts on a placed object, ten times the 1 mm largest error
  synthesis' closed-loop stage ranks a nominal twin run on (``closed_loop.
  DEFAULT_TOLERANCE``), so a run the stage accepts is ok here and one that fails here the
  stage eliminates with this reason. Not the largest error along the way: a transit the
  arm cannot follow exactly near its workspace's edge strays 14-25 mm from its reference and
  still places the cube within 1 mm (``validate --scene pick_place --seed 5``), and a force
  pulse pushes the tcp off for a moment; a blocked arm is what the rules above catch. The
  path bar is where the task model says the task may vary: that transit strays where the
  demonstrations' spread is wide, while an arm that cannot reach a three-frame relay path
  (``tests/worlds.py`` ``make_relay``, 12 demonstrations, a robot ``check`` refuses: poses not
  reached) strayed 67 mm where its bar is 22 mm (3 sigma 12 mm), and said "run ok" until the
  bar (it ends within 0.01 mm of the last pose). Measured 2026-12-15: ``validate --scene
  pick_place --seed 5`` contexts 0, 1, 6 stray 14.4, 24.5, 17.4 mm where the bar is 21.4,
  21.8, 21.4 mm: context 1 now fails, as ``check`` refuses it (a pose 3.6 mm from reach);
  context 6, which ``check`` also refuses (4.0 mm), still passes. A bar of ``PATH_SIGMAS``
  sigma alone (at least 10 mm) failed context 0 as well, which ``check`` passes.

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

__all__ = [
    "FORCE_WITHIN",
    "PATH_SIGMAS",
    "PLACEMENT_ANGLE",
    "PLACEMENT_LIMIT",
    "PRESS_LIMIT",
    "SATURATION_TIME",
    "TRACKING_LIMIT",
    "path_summary",
    "run_failure",
    "touch_summary",
    "tube_radius",
]

SATURATION_TIME = 0.2  # [s]: a joint at its torque limit this long while tracking fails
TRACKING_LIMIT = 10e-3  # [m]: a tcp farther than this from the last pose at the end fails
PATH_SIGMAS = 3.0  # the path bar: this many standard deviations of the task model's tube
PLACEMENT_LIMIT = 10e-3  # [m]: an object placed farther than this from its target fails
PLACEMENT_ANGLE = 5.0  # [deg]: ... or turned more than this
PRESS_LIMIT = 1e-3  # [m]: a pressing whose tcp error RMS exceeds this fails
FORCE_WITHIN = 0.9  # a pressing force within its tolerance on less of the ticks fails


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
    outcome = _task_outcome(m)
    if outcome:
        return outcome
    path = m.get("path") or {}
    if path.get("judged") and path["worst_ratio"] > 1.0:
        return (
            f"off the path: the tcp strayed {path['worst_error_mm']:.1f} mm from its reference "
            f"at t={path['worst_at_s']:.3f} s (> the path bar {path['worst_bar_mm']:.1f} mm "
            f"there: {TRACKING_LIMIT * 1e3:g} mm + {PATH_SIGMAS:g} sigma of the task model's "
            "tube)"
        )
    return ""


def _task_outcome(m: Mapping[str, Any]) -> str:
    """The placement or pressing outside its bar, in words ("" when within or not measured)."""
    place = m.get("placement") or {}
    mm, deg = place.get("position_error_mm"), place.get("angle_error_deg", 0.0)
    if mm is not None and deg is not None and (mm > PLACEMENT_LIMIT * 1e3 or deg > PLACEMENT_ANGLE):
        return (
            f"object placed {mm:.1f} mm / {deg:.1f} deg from its target (> "
            f"{PLACEMENT_LIMIT * 1e3:g} mm / {PLACEMENT_ANGLE:g} deg)"
        )
    rms = ((m.get("pressing") or {}).get("position_error_mm") or {}).get("rms")
    if rms is not None and rms > PRESS_LIMIT * 1e3:
        return f"pressing off its path: tcp error RMS {rms:.2f} mm (> {PRESS_LIMIT * 1e3:g} mm)"
    force = m.get("contact_force") or {}
    within = force.get("fraction_within")
    if within is not None and within < FORCE_WITHIN:
        return (
            f"pressing force within {force['target_n']:g} +- {force['tolerance_n']:g} N on only "
            f"{100 * within:.0f} % of the pressing (< {100 * FORCE_WITHIN:g} %)"
        )
    return ""


def tube_radius(covariance: npt.ArrayLike) -> np.ndarray:
    """The task model's tube per trajectory sample: the standard deviation of the position
    along its widest axis, ``sqrt(max eig Σ[:3, :3])`` [m], from the reproduced
    trajectory's covariance ``(T, 6, 6)`` (or ``(T, 3, 3)``).  # (T,)"""
    C = np.asarray(covariance, dtype=float)[:, :3, :3]
    return np.sqrt(np.maximum(np.linalg.eigvalsh(0.5 * (C + C.transpose(0, 2, 1)))[:, -1], 0.0))


def path_summary(
    t: npt.ArrayLike, error: npt.ArrayLike, tube: npt.ArrayLike | None, tracking: npt.ArrayLike
) -> dict[str, Any]:
    """``run.json``'s ``path``: the tracking error against the task's path bar
    ``TRACKING_LIMIT + PATH_SIGMAS tube`` on every tracking tick.

    Args:
        t: Tick times [s].  # (T,)
        error: Distance of the tcp from its reference [m].  # (T,)
        tube: The tube radius at each tick's reference (:func:`tube_radius`, re-timed with
            the task) [m], or None (no task model: the path is not judged).  # (T,)
        tracking: Whether each tick tracks the task reference.  # (T,) bool

    Returns:
        ``{"judged", "sigmas", "limit_mm", "worst_ratio", "worst_error_mm", "worst_bar_mm",
        "worst_at_s", "largest_error_mm"}`` (the tick where error / bar is largest); without a
        tube ``{"judged": False, "why"}``.
    """
    if tube is None:
        return {"judged": False, "why": "the trajectory has no covariance (task model tube)"}
    t, err = np.asarray(t, dtype=float), np.asarray(error, dtype=float)
    on = np.asarray(tracking, dtype=bool)
    if not on.any():
        return {"judged": False, "why": "no tick tracked the task"}
    bar = TRACKING_LIMIT + PATH_SIGMAS * np.asarray(tube, dtype=float)  # (T,) [m]
    ratio = np.where(on, err / bar, -np.inf)
    k = int(np.argmax(ratio))
    return {
        "judged": True,
        "sigmas": PATH_SIGMAS,
        "limit_mm": TRACKING_LIMIT * 1e3,
        "worst_ratio": float(ratio[k]),
        "worst_error_mm": float(err[k] * 1e3),
        "worst_bar_mm": float(bar[k] * 1e3),
        "worst_at_s": float(t[k]),
        "largest_error_mm": float(np.max(err[on]) * 1e3),
    }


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
