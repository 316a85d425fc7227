"""The task's events in the reproduction (flexauto.pbd.events): the tcp stands at the declared
pose while the grip changes, the path is the model's away from it, and the shipped
pick-and-place reproduction passes through task.toml's events."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from flexauto.demos import DemoSet, read_frames_json
from flexauto.errors import PbdError
from flexauto.geometry import SE3, qconj, qlog, qmul, rot_z
from flexauto.pbd import TaskModel, TaskTrajectory
from flexauto.pbd.events import HIGH, LOW, RAMP, TaskEvent, events_from_task, honour_events

SCENE = Path(__file__).resolve().parents[1] / "scenes" / "pick_place"
DOWN = [0.0, 1.0, 0.0, 0.0]  # tcp z down
TASK = {
    "events": [
        {"name": "pick", "frame": "pick", "grip": "rise",
         "tcp_position": [0, 0, 0.025], "tcp_quaternion": DOWN},
        {"name": "place", "frame": "place", "grip": "fall",
         "tcp_position": [0, 0, 0.025], "tcp_quaternion": DOWN},
    ]
}  # fmt: skip
FRAMES = {
    "pick": SE3(rot_z(np.deg2rad(20.0)), [0.4, -0.2, 0.1]),
    "place": SE3(rot_z(np.deg2rad(-30.0)), [0.4, 0.2, 0.15]),
}


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle between unit quaternions [rad].  # (T,)"""
    return 2.0 * np.linalg.norm(qlog(qmul(a, qconj(b))), axis=-1)


def _trajectory(n: int = 201) -> TaskTrajectory:
    """A pick-and-place-like path that misses the events by about a millimetre and a degree,
    with a smooth grip that rises around s = 0.25 and falls around s = 0.75."""
    s = np.linspace(0.0, 1.0, n)
    grip = 1.0 / (1.0 + np.exp(-(s - 0.25) / 0.02)) - 1.0 / (1.0 + np.exp(-(s - 0.75) / 0.02))
    ends = [FRAMES[f] @ SE3.from_pos_quat([0.001, -0.0007, 0.0245], DOWN) for f in FRAMES]
    a = np.clip((s - 0.4) / 0.2, 0.0, 1.0)[:, None]
    pos = (1 - a) * ends[0].translation + a * ends[1].translation
    lift = np.sin(np.pi * np.clip((s - 0.35) / 0.3, 0.0, 1.0))  # up between the two grips
    pos = pos + 0.03 * lift[:, None] * np.array([0.0, 0.0, 1.0])
    tilt = SE3.from_pos_quat([0, 0, 0], [np.cos(0.01), np.sin(0.01), 0.0, 0.0])
    q = np.array([(ends[0] @ tilt).quaternion] * n)
    q[s > 0.5] = (ends[1] @ tilt).quaternion
    cov = np.tile(np.eye(6) * 1e-6, (n, 1, 1))
    return TaskTrajectory(t=8.0 * s, position=pos, quaternion=q, covariance=cov,
                          extras={"grip": grip})  # fmt: skip


def test_the_tcp_stands_at_each_event_while_the_grip_changes() -> None:
    traj = _trajectory()
    events = events_from_task(TASK)
    out = honour_events(traj, events, FRAMES)
    g = traj.extras["grip"]
    s = traj.t / traj.t[-1]
    for ev, changing in zip(events, ((s < 0.5) & (g > LOW) & (g < HIGH),
                                     (s > 0.5) & (g > LOW) & (g < HIGH)), strict=True):  # fmt: skip
        target = ev.pose(FRAMES)
        assert changing.sum() > 10
        assert np.abs(out.position[changing] - target.translation).max() < 1e-12
        assert _angle(out.quaternion[changing], target.quaternion[None]).max() < 1e-9
    # before it, the model missed by about a millimetre and a degree
    assert np.linalg.norm(traj.position[100 // 2] - events[0].pose(FRAMES).translation) > 5e-4
    # away from the events (farther than RAMP of phase) the path is the model's
    rise, fall = np.flatnonzero((s < 0.5) & (g > LOW)), np.flatnonzero((s > 0.5) & (g > LOW))
    far = (s < s[rise[0]] - RAMP) | ((s > s[rise[-1]] + RAMP) & (s < s[fall[0]] - RAMP))
    far |= s > s[fall[-1]] + RAMP
    assert far.sum() > 50
    np.testing.assert_array_equal(out.position[far], traj.position[far])
    np.testing.assert_array_equal(out.quaternion[far], traj.quaternion[far])
    # blended smoothly: no step larger than the model's own plus the correction spread over RAMP
    step, own = (np.linalg.norm(np.diff(x.position, axis=0), axis=1) for x in (out, traj))
    assert step.max() < own.max() + 2e-3 / (RAMP * 200)
    # the tube and the grip are the model's; the quaternions stay unit and sign-continuous
    assert out.covariance is traj.covariance and out.extras is traj.extras
    np.testing.assert_allclose(np.linalg.norm(out.quaternion, axis=1), 1.0, atol=1e-12)
    assert (np.sum(out.quaternion[1:] * out.quaternion[:-1], axis=1) > 0).all()


def test_no_events_is_the_model_itself() -> None:
    traj = _trajectory()
    assert honour_events(traj, (), FRAMES) is traj
    assert events_from_task({}) == ()


def test_event_errors_name_the_event() -> None:
    traj = _trajectory()
    events = events_from_task(TASK)
    no_grip = TaskTrajectory(traj.t, traj.position, traj.quaternion, traj.covariance)
    with pytest.raises(PbdError, match="no grip signal"):
        honour_events(no_grip, events, FRAMES)
    twice = (*events, TaskEvent("again", "pick", "rise", np.zeros(3), np.array(DOWN)))
    with pytest.raises(PbdError, match=r"'again' .*1 rise edge"):
        honour_events(traj, twice, FRAMES)
    with pytest.raises(PbdError, match="frame 'place' is not among the task frames"):
        honour_events(traj, events, {"pick": FRAMES["pick"]})
    with pytest.raises(PbdError, match=r"task.events\[0\]: frame = 'pick', grip = 'up'"):
        events_from_task({"events": [dict(TASK["events"][0], grip="up")]})
    with pytest.raises(PbdError, match="tcp_position"):
        TaskEvent.from_table({"frame": "pick", "grip": "rise"})
    assert "grip rise at [0, 0, 0.025] m in 'pick'" in repr(events[0])


def test_shipped_reproduction_passes_through_task_toml_events() -> None:
    task = tomllib.loads((SCENE / "task.toml").read_text())["task"]
    events = events_from_task(task)
    frames = read_frames_json(SCENE / "frames.json")
    model = TaskModel.fit(DemoSet.from_folder(SCENE / "demos"))
    plain = model.reproduce(frames)
    through = model.reproduce(frames, events=events)
    g = plain.extras["grip"]
    rise = int(np.argmax(g > 0.5))
    fall = rise + int(np.argmax(g[rise:] < 0.5))
    for k, ev in ((rise, events[0]), (fall, events[1])):
        target = ev.pose(frames)
        # the model alone misses the declared pose by 0.2-2 mm at the grip edge
        assert 2e-4 < np.linalg.norm(plain.position[k] - target.translation) < 2e-3
        assert np.linalg.norm(through.position[k] - target.translation) < 1e-12
        assert _angle(through.quaternion[k : k + 1], target.quaternion[None])[0] < 1e-9
    # the start, the transit and the end are the model's
    for k in (0, (rise + fall) // 2, len(g) - 1):
        np.testing.assert_array_equal(through.position[k], plain.position[k])
