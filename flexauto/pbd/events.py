"""The task's events in the reproduction: the tool stands at the declared pose while it grips.

Why: a demonstrator's hand misses a grasp by millimetres (the shipped pick-and-place demos: 2 mm
RMS per demonstration, so the mean of nine misses the pick by 1.1 mm), and the TP-GMM reproduces
that mean, its tremor included (the reproduced tcp wanders 0.2-0.3 mm between samples while the
fingers close). The cube is held where the fingers caught it and let go where the tcp stands
when they open, so both misses reach the placement one to one (``flexauto demo``: grasp 1.06 mm
and release 0.58 mm off ``task.toml``'s events, placed 0.61 mm; the cube caught 0.6 mm low on its
faces was let go 0.7 mm above the shelf and caught 0.48 deg tilted, landed on an edge and slid
0.25 mm). A robot engineer takes the grasp from the object's geometry and the demonstration for
the motion around it: ``task.toml``'s ``[[task.events]]`` declare the tcp pose in a task frame
at each grip edge (``grip = "rise"`` / ``"fall"``).

What: :func:`honour_events` takes the reproduced trajectory and, for each event, the grip's
transition around the matching edge (the ``k``-th ``rise`` event: the ``k``-th time the learned
``grip`` rises through 0.5; the transition: where ``grip`` lies strictly between :data:`LOW` and
:data:`HIGH`). Over the transition the tcp stands at the event pose (position and orientation,
in the event's frame as it sits now); over :data:`RAMP` of phase on either side the correction
fades in and out (smoothstep of the position offset and of the rotation vector to the event
orientation), so the path stays smooth and away from the events it is the model's own. The
covariance tube and the grip are the model's. The time scaling keeps the gripper's own motion
on that still stretch (:mod:`flexauto.synthesis.timing`: the fingers are path coordinates with
their speed limits), so the ranked law waits there as a robot program waits for its gripper.

Measured (``flexauto demo --scene pick_place``, the best robot's ranked law; placement against
the pose the cube had at the first tick): the tcp at the grasp and the release 1.06 / 0.58 mm ->
0.004 / 0.003 mm off the events (tracking only), placed 0.61 -> 0.16 mm (0.11 mm against the
cube's rest pose, :mod:`flexauto.control.run`), task 5.82 -> 5.55 s;
``flexauto validate --scene pick_place --contexts 12 --seed 7`` on that robot: placement median
0.35 -> 0.13 mm, worst 1.24 -> 0.33 mm (0.074 / 0.31 mm against the rest pose). What was left
then was the cube giving 0.1-0.2 mm in the finger pads during the transport (their 4 ms
contact; with 1 ms, ``modules_xml/gripper.xml``, placed 0.017 mm).

The window :data:`LOW` / :data:`HIGH`: with 0.01 / 0.99 the learned grip's long tails started
the hold while the reproduction still descended 11 mm above the grasp (placed 0.15 mm, but the
task 6.14 s); between 0.05 and 0.95 the hold covers where the model itself stands within
1.5 mm of the event.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from flexauto.errors import PbdError
from flexauto.geometry import SE3, qconj, qexp, qlog, qmul
from flexauto.pbd.trajectory import TaskTrajectory

__all__ = ["HIGH", "LOW", "RAMP", "TaskEvent", "events_from_task", "honour_events"]

LOW, HIGH = 0.05, 0.95  # the grip is changing while strictly between these
RAMP = 0.05  # phase over which the correction fades in before and out after a transition


@dataclass(frozen=True)
class TaskEvent:
    """The tcp pose in a task frame at one grip edge.

    Attributes:
        name: The event's name (``task.toml`` ``name``).
        frame: The task frame the pose is given in.
        grip: ``"rise"`` (the gripper closes) or ``"fall"`` (it opens).
        position: Tcp position in the frame [m].  # (3,)
        quaternion: Tcp orientation in the frame ``(w, x, y, z)``, unit.  # (4,)
    """

    name: str
    frame: str
    grip: str
    position: np.ndarray
    quaternion: np.ndarray

    @classmethod
    def from_table(cls, table: Mapping[str, Any], where: str = "task.events") -> TaskEvent:
        """One ``[[task.events]]`` table (as :func:`flexauto.task_toml.read_task_toml` checked
        it: known keys, a finite pose, a unit quaternion).

        Raises:
            PbdError: No ``frame``, a ``grip`` other than ``rise`` / ``fall``, or no pose.
        """
        grip, frame = table.get("grip"), table.get("frame")
        if grip not in ("rise", "fall") or not isinstance(frame, str):
            raise PbdError(
                f"{where}: frame = {frame!r}, grip = {grip!r}; an event names a task frame "
                "and grip = 'rise' or 'fall'"
            )
        try:
            p = np.asarray(table["tcp_position"], dtype=float).reshape(3)
            q = np.asarray(table["tcp_quaternion"], dtype=float).reshape(4)
        except (KeyError, TypeError, ValueError) as exc:
            raise PbdError(
                f"{where}: tcp_position [m] (3 numbers) and tcp_quaternion (w, x, y, z) are "
                f"needed ({exc})"
            ) from exc
        name = str(table.get("name", f"{frame} {grip}"))
        return cls(name, frame, str(grip), p, q / np.linalg.norm(q))

    def pose(self, frames: Mapping[str, SE3]) -> SE3:
        """The event's tcp pose in the world for the frames ``frames``.

        Raises:
            PbdError: ``frames`` has no frame of the event's name.
        """
        if self.frame not in frames:
            raise PbdError(
                f"event {self.name!r}: frame {self.frame!r} is not among the task frames "
                f"{sorted(frames)}"
            )
        return frames[self.frame] @ SE3.from_pos_quat(self.position, self.quaternion)

    def __repr__(self) -> str:
        p = ", ".join(f"{v:g}" for v in self.position)
        return f"TaskEvent({self.name!r}, grip {self.grip} at [{p}] m in {self.frame!r})"


def events_from_task(task: Mapping[str, Any], where: str = "task.toml") -> tuple[TaskEvent, ...]:
    """The events of a ``[task]`` table (its ``events`` list; none when absent)."""
    return tuple(
        TaskEvent.from_table(ev, f"{where}: task.events[{i}]")
        for i, ev in enumerate(task.get("events", []))
    )


def _transitions(grip: np.ndarray, kind: str) -> list[tuple[int, int]]:
    """``(first, last)`` sample of every transition of ``grip`` through 0.5 of ``kind``
    (rise / fall), widened to where ``grip`` is strictly between :data:`LOW` and :data:`HIGH`."""
    above = grip > 0.5
    step = np.flatnonzero(above[1:] != above[:-1]) + 1  # first sample on the other side
    out = []
    for k in step:
        if above[k] != (kind == "rise"):
            continue
        a, b = k - 1, k
        while a > 0 and LOW < grip[a - 1] < HIGH:
            a -= 1
        while b < len(grip) - 1 and LOW < grip[b + 1] < HIGH:
            b += 1
        out.append((int(a), int(b)))
    return out


def _weight(s: np.ndarray, s_a: float, s_b: float) -> np.ndarray:
    """1 on ``[s_a, s_b]``, a smoothstep to 0 over :data:`RAMP` either side.  # (T,)"""
    u = np.clip(np.minimum(s - (s_a - RAMP), (s_b + RAMP) - s) / RAMP, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def honour_events(
    traj: TaskTrajectory, events: Sequence[TaskEvent], frames: Mapping[str, SE3]
) -> TaskTrajectory:
    """``traj`` standing at each event's pose while its grip changes (see the module docs).

    Args:
        traj: The reproduced trajectory (with a ``grip`` extra when there are events).
        events: The task's events, in ``task.toml`` order.
        frames: The task frames ``traj`` was reproduced for (world).

    Raises:
        PbdError: Events but no ``grip``, or fewer grip edges of a kind than events of it.
    """
    if not events:
        return traj
    grip = traj.extras.get("grip")
    if grip is None:
        raise PbdError(
            f"task events {[e.name for e in events]}: the trajectory has no grip signal "
            "(the demonstrations have no grip column)"
        )
    g = np.asarray(grip, dtype=float)
    t = np.asarray(traj.t, dtype=float)
    s = (t - t[0]) / max(t[-1] - t[0], 1e-12)
    pos, quat = np.array(traj.position, dtype=float), np.array(traj.quaternion, dtype=float)
    edges = {kind: _transitions(g, kind) for kind in ("rise", "fall")}
    used = {"rise": 0, "fall": 0}
    for ev in events:
        found = edges[ev.grip]
        if used[ev.grip] >= len(found):
            raise PbdError(
                f"task event {ev.name!r} (grip {ev.grip}): the reproduced grip has "
                f"{len(found)} {ev.grip} edge(s) through 0.5 for {used[ev.grip] + 1} such events"
            )
        a, b = found[used[ev.grip]]
        used[ev.grip] += 1
        w = _weight(s, float(s[a]), float(s[b]))[:, None]  # (T, 1)
        target = ev.pose(frames)
        pos = pos + w * (target.translation - pos)
        qt = target.quaternion
        delta = qlog(qmul(qt[None, :], qconj(quat)))  # (T, 3) half rotation vector, world
        q = qmul(qexp(w * delta), quat)
        quat = q * np.where(np.sum(q * quat, axis=1) < 0.0, -1.0, 1.0)[:, None]
    return dataclasses.replace(traj, position=pos, quaternion=quat)
