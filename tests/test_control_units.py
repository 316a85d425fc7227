"""Gains, the reference resampling and the start-up point-to-point profile."""

from __future__ import annotations

import numpy as np
import pytest

from flexauto.control import Gains, PointToPoint, TaskReference
from flexauto.errors import ControlError


def test_gains_defaults_and_overrides() -> None:
    g = Gains.default()
    assert g.kp > 0 and g.k_v == 100.0 and g.tracker_bandwidth == 150.0
    assert g.with_(k_v=20.0).k_v == 20.0
    assert Gains.from_mapping({"kp": 400}).kp == 400
    with pytest.raises(ControlError, match="unknown gain"):
        Gains.from_mapping({"kq": 1.0})
    with pytest.raises(ControlError, match="positive"):
        Gains(kv=-1.0)


def test_reference_derivatives_of_a_known_motion() -> None:
    t = np.linspace(0.0, 4.0, 201)
    rate = 0.4  # [rad/s] about world z
    pos = np.column_stack([0.1 * t**2, np.sin(t), np.zeros_like(t)])
    quat = np.column_stack([np.cos(rate * t / 2), 0 * t, 0 * t, np.sin(rate * t / 2)])
    ref = TaskReference.from_arrays(t, pos, quat, dt=0.002, signals={"grip": t > 2})
    k = np.arange(200, len(ref) - 200)  # away from the spline ends
    tt = ref.t[k]
    np.testing.assert_allclose(ref.v[k, 0], 0.2 * tt, atol=1e-4)
    np.testing.assert_allclose(ref.a[k, 1], -np.sin(tt), atol=2e-3)
    np.testing.assert_allclose(ref.w[k], np.tile([0, 0, rate], (k.size, 1)), atol=1e-6)
    np.testing.assert_allclose(ref.wd[k], 0.0, atol=1e-4)
    assert ref.signal("grip", 0) == 0.0 and ref.signal("grip", len(ref) - 1) == 1.0
    np.testing.assert_array_equal(ref.sample(10**6).p, ref.p[-1])


def test_reference_rejects_bad_input() -> None:
    t = np.linspace(0, 1, 10)
    with pytest.raises(ControlError, match="unit"):
        TaskReference.from_arrays(t, np.zeros((10, 3)), np.zeros((10, 4)) + 0.3)
    with pytest.raises(ControlError, match="increasing"):
        TaskReference.from_arrays(t[::-1], np.zeros((10, 3)), np.tile([1, 0, 0, 0], (10, 1)))


def test_point_to_point_respects_the_scaled_limits() -> None:
    q0, q1 = np.zeros(3), np.array([1.5, -0.4, 2.5])
    v, a = np.array([1.2, 1.2, 1.0]), np.array([2.6, 2.6, 2.0])
    p2p = PointToPoint.within_limits(q0, q1, v, a, scale=0.5)
    ts = np.linspace(0, p2p.duration, 2001)
    q, qd, qdd = map(np.array, zip(*(p2p(float(t)) for t in ts), strict=True))
    np.testing.assert_allclose(q[0], q0)
    np.testing.assert_allclose(q[-1], q1)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    assert np.all(np.abs(qd).max(0) <= 0.5 * v + 1e-9)
    assert np.all(np.abs(qdd).max(0) <= 0.5 * a + 1e-9)
    # the binding joint actually reaches its limit (the fastest such profile)
    assert (
        np.max(np.abs(qd).max(0) / (0.5 * v)) > 0.999
        or np.max(np.abs(qdd).max(0) / (0.5 * a)) > 0.99
    )
