"""Exp/log maps, parallel transport and Karcher means on R^n x S^3 (property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from flexauto.geometry import qconj, qexp, qlog, qmul
from flexauto.pbd.manifold import Manifold, sphere_transport

finite = st.floats(-1.0, 1.0, allow_nan=False)
vec4 = arrays(np.float64, 4, elements=finite)
vec3 = arrays(np.float64, 3, elements=st.floats(-1.5, 1.5, allow_nan=False))
M = Manifold.pose(n_extra=1)  # t, R^3, S^3, grip


def unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    assume(n > 1e-3)
    return v / n


@settings(deadline=None)
@given(vec4, vec3)
def test_exp_log_inverse(g: np.ndarray, w: np.ndarray) -> None:
    g = unit(g)
    assume(np.linalg.norm(w) < np.pi / 2 - 1e-3)  # inside the injectivity radius of SO(3)
    x = qmul(g, qexp(w))
    assert np.allclose(qlog(qmul(qconj(g), x)), w, atol=1e-9)


@settings(deadline=None)
@given(vec4, vec4)
def test_log_exp_and_antipodes(g: np.ndarray, x: np.ndarray) -> None:
    g, x = unit(g), unit(x)
    assume(abs(g @ x) > 1e-9)  # off the cut locus (rotation by exactly pi)
    w = qlog(qmul(qconj(g), x))
    assert np.linalg.norm(w) <= np.pi / 2 + 1e-12
    back = qmul(g, qexp(w))
    assert min(np.linalg.norm(back - x), np.linalg.norm(back + x)) < 1e-9
    # x and -x are the same rotation: the same logarithm, exactly
    assert np.array_equal(qlog(qmul(qconj(g), -x)), w)
    assert np.array_equal(qlog(qmul(qconj(-g), x)), w)


@settings(deadline=None)
@given(vec4, vec4, vec3, vec3)
def test_transport_is_an_isometry(g: np.ndarray, h: np.ndarray, a: np.ndarray, b: np.ndarray):
    g, h = unit(g), unit(h)
    P = sphere_transport(g, h)
    assert np.allclose(P.T @ P, np.eye(3), atol=1e-9)
    assert np.isclose((P @ a) @ (P @ b), a @ b, atol=1e-9)
    # transporting back undoes it, and the geodesic's own direction is carried along it
    assert np.allclose(sphere_transport(h, g) @ P, np.eye(3), atol=1e-9)
    v = qlog(qmul(qconj(g), h))
    assume(np.linalg.norm(v) < np.pi / 2 - 1e-3)
    assert np.allclose(P @ v, -qlog(qmul(qconj(h), g)), atol=1e-9)


def test_transport_in_the_ambient_space() -> None:
    """The transported vector, written in R^4, is tangent at h and equals the sphere formula."""
    rng = np.random.default_rng(0)
    g, h = (x / np.linalg.norm(x) for x in rng.normal(size=(2, 4)))
    h = h if g @ h > 0 else -h
    w = rng.normal(size=3)
    v4 = qmul(g, np.concatenate([[0.0], w]))
    expected = v4 - (h @ v4) / (1 + g @ h) * (g + h)
    got = qmul(h, np.concatenate([[0.0], sphere_transport(g, h) @ w]))
    assert abs(got @ h) < 1e-12 and np.allclose(got, expected, atol=1e-12)
    assert np.allclose(sphere_transport(g, g), np.eye(3), atol=1e-12)


def test_product_manifold_blocks() -> None:
    assert (M.ambient_dim, M.tangent_dim) == (9, 8)
    rng = np.random.default_rng(1)
    base = np.concatenate([[0.2], rng.normal(size=3), [1.0, 0, 0, 0], [0.5]])
    v = rng.normal(scale=0.3, size=(5, 8))
    x = M.exp(base, v)
    assert np.allclose(M.log(base, x), v, atol=1e-12)
    assert np.allclose(M.log_all(base[None], x)[0], v, atol=1e-12)
    P = M.transport(base, x)
    assert P.shape == (5, 8, 8) and np.allclose(P[:, :4, :4], np.eye(4))
    assert np.allclose(P[:, 7, 7], 1.0)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_karcher_mean(seed: int) -> None:
    rng = np.random.default_rng(seed)
    centre = unit(rng.normal(size=4))
    w = rng.normal(scale=0.3, size=(20, 3))
    w -= w.mean(axis=0)  # tangent vectors with zero mean at the centre
    S3 = Manifold(("S3",), (4,))
    x = qmul(centre, qexp(w))
    x[::3] *= -1.0  # sign flips do not move the mean
    mu = S3.mean(x, np.full((1, 20), 1 / 20), x[:1], iters=50)[0]
    assert np.allclose(np.sum(qlog(qmul(qconj(mu), x)), axis=0), 0.0, atol=1e-9)
    assert min(np.linalg.norm(mu - centre), np.linalg.norm(mu + centre)) < 0.05
