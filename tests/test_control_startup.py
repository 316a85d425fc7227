"""The start-up move: quintic segments through waypoints within the limits the guard
enforces, and the collision-free route around the scene (an IMPROV arm at the door, whose
direct move from rest sweeps the pen through the door)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.assembly.arm import ArmModel
from flexauto.assembly.assembly import Assembly
from flexauto.backends.collision import CollisionCheck
from flexauto.backends.scene import SceneSetup, build_world
from flexauto.control.startup import (
    APPROACH_DISTANCES,
    PointToPoint,
    StartupMove,
    collision_free_via,
    first_collision,
)
from flexauto.errors import ControlError
from flexauto.modules.sets import ModuleSet

# The synthesis best of the reduced IMPROV kit on the door task, at its ranked start.
SEQUENCE = "1,23,4,22,6,5,21,12,pen"
Q_START = np.array([-1.08515, -0.0651, -2.07493, 1.73527, -1.41313, 1.36611])
V, A = np.full(6, 1.2566), np.full(6, 2.618)  # PowerBall limits from modules.json


def test_one_segment_is_the_point_to_point_move() -> None:
    move = StartupMove.within_limits([np.zeros(6), Q_START], V, A, 0.5)
    p2p = PointToPoint.within_limits(np.zeros(6), Q_START, V, A, 0.5)
    assert move.duration == p2p.duration
    for t in np.linspace(-0.1, p2p.duration + 0.2, 37):
        for got, want in zip(move(float(t)), p2p(float(t)), strict=True):
            assert np.array_equal(got, want)


waypoint = st.lists(st.floats(-2.9, 2.9), min_size=3, max_size=3).map(np.array)


@settings(max_examples=40, deadline=None)
@given(st.lists(waypoint, min_size=2, max_size=5), st.floats(0.2, 1.0))
def test_segments_stop_at_each_waypoint_within_the_scaled_limits(
    waypoints: list[np.ndarray], scale: float
) -> None:
    v, a = np.array([1.2566, 2.0, 0.5]), np.array([2.618, 4.0, 1.0])
    move = StartupMove.within_limits(waypoints, v, a, scale)
    start = 0.0
    for seg, w0, w1 in zip(move.segments, waypoints, waypoints[1:], strict=False):
        for t, w in ((start, w0), (start + seg.duration, w1)):
            q, qd, qdd = move(t)
            assert np.allclose(q, w, atol=1e-9) and np.allclose(qd, 0.0, atol=1e-9)
        ts = np.linspace(start, start + seg.duration, 201)
        _, qd, qdd = zip(*(move(float(t)) for t in ts), strict=True)
        assert np.all(np.abs(qd) <= scale * v * (1 + 1e-9))  # the guard trips at 1.5 v
        assert np.all(np.abs(qdd) <= scale * a * (1 + 1e-9))
        start += seg.duration
    assert move.duration == pytest.approx(start)
    assert np.allclose(move(move.duration + 1.0)[0], waypoints[-1], rtol=0, atol=1e-12)


def test_a_move_needs_a_start_and_a_goal() -> None:
    with pytest.raises(ControlError, match=r"start and a goal \(2 waypoints or more\), got 1"):
        StartupMove.within_limits([np.zeros(6)], V, A)


@pytest.fixture(scope="module")
def door(improv_inventory: Path) -> tuple[ArmModel, CollisionCheck]:
    kit = ModuleSet.load(improv_inventory, ee="pen")
    assembly = Assembly.from_string(SEQUENCE, kit.library)
    setup = SceneSetup.load("door")
    world = build_world(assembly, setup, setup.frames)
    bodies = setup.raw.get("scene", {}).get("collision_bodies")
    return ArmModel.from_assembly(assembly, setup.base_pose), CollisionCheck(
        world, assembly, bodies
    )


def test_the_direct_move_is_kept_when_it_is_free(door: tuple[ArmModel, CollisionCheck]) -> None:
    arm, _ = door
    calls: list[np.ndarray] = []

    def free(q: np.ndarray) -> str:
        calls.append(q)
        return ""

    assert collision_free_via(arm, np.zeros(6), Q_START, free) == ((), "")
    assert len(calls) >= np.abs(Q_START).max() / 0.02  # checked along the move, not only ends
    assert collision_free_via(arm, np.zeros(6), Q_START, lambda q: "always") == (None, "always")


def test_a_move_through_the_door_is_routed_around_it(
    door: tuple[ArmModel, CollisionCheck],
) -> None:
    arm, check = door
    rest = np.zeros(6)
    assert not check.verdict(arm.full_q(rest)) and not check.verdict(arm.full_q(Q_START))
    direct = first_collision(arm, [rest, Q_START], check.verdict)
    assert "hits scene body door" in direct
    via, why = collision_free_via(arm, rest, Q_START, check.verdict)
    assert why == direct and via
    assert first_collision(arm, [rest, *via, Q_START], check.verdict) == ""
    # the route found first: the first pose backed off along the tool axis
    start, back = arm.tcp_pose(Q_START), arm.tcp_pose(via[0])
    offset = start.translation - back.translation
    assert np.linalg.norm(offset) == pytest.approx(
        min(APPROACH_DISTANCES, key=lambda d: abs(d - np.linalg.norm(offset))), abs=1e-4
    )
    assert np.allclose(offset / np.linalg.norm(offset), start.rotation[:, 2], atol=1e-3)
    assert np.allclose(back.rotation, start.rotation, atol=1e-3)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6), min_size=2, max_size=4),
    st.floats(-0.5, 30.0),
)
def test_the_move_as_floats_is_the_arrays_bit_for_bit(
    waypoints: list[list[float]], t: float
) -> None:
    """``blend_at(t)``'s factors (the fused start-up tick's input) give, as float products,
    the very values ``move(t)`` computes with numpy, in every segment, before the start and
    after the end."""
    move = StartupMove.within_limits(waypoints, np.full(6, 2.0), np.full(6, 5.0))
    h, hd, hdd, q0, delta = move.blend_at(t)
    assert all(type(v) is float for v in (h, hd, hdd, *q0, *delta))
    floats = (
        [a + h * d for a, d in zip(q0, delta, strict=True)],
        [hd * d for d in delta],
        [hdd * d for d in delta],
    )
    for a, f in zip(move(t), floats, strict=True):
        assert a.tobytes() == np.array(f).tobytes()
    assert move.duration == sum(s.duration for s in move.segments)
