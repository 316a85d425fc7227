"""Gaussian mixture regression: Euclidean formulas, between-component term, Riemannian case."""

from __future__ import annotations

import numpy as np

from flexauto.geometry import qconj, qexp, qlog, qmul
from flexauto.pbd.gmr import gmr, time_weights
from flexauto.pbd.manifold import Manifold


def test_single_component_is_the_conditional_gaussian() -> None:
    out = Manifold.euclidean(2)
    mu = np.array([[0.5, 1.0, -1.0]])
    S = np.array([[[0.1, 0.05, 0.02], [0.05, 0.3, 0.0], [0.02, 0.0, 0.2]]])
    t = np.array([0.2, 0.5, 0.9])
    m, C = gmr(out, np.ones(1), mu, S, t)
    gain = S[0, 1:, 0] / S[0, 0, 0]
    assert np.allclose(m, mu[0, 1:] + (t[:, None] - 0.5) * gain)
    assert np.allclose(C, S[0, 1:, 1:] - np.outer(gain, S[0, 0, 1:]))


def test_between_component_spread_is_included() -> None:
    """Two equally likely components at the same time: the covariance holds their spread."""
    out = Manifold.euclidean(1)
    mu = np.array([[0.5, -1.0], [0.5, 1.0]])
    S = np.tile(np.diag([0.01, 0.04]), (2, 1, 1))
    m, C = gmr(out, np.array([0.5, 0.5]), mu, S, np.array([0.5]))
    assert np.allclose(m, 0.0) and np.isclose(C[0, 0, 0], 0.04 + 1.0)
    h = time_weights(np.array([0.5, 0.5]), mu[:, 0], S[:, 0, 0], np.array([0.5]))
    assert np.allclose(h, 0.5)


def test_riemannian_gmr_follows_a_rotation() -> None:
    """Components along a rotation about z: GMR interpolates the rotation smoothly."""
    out = Manifold(("S3",), (4,))
    K = 6
    tk = np.linspace(0, 1, K)
    q = qexp(np.column_stack([np.zeros(K), np.zeros(K), 0.6 * tk]))  # angle 1.2 t about z
    mu = np.column_stack([tk, q])
    S = np.tile(np.diag([0.01, 1e-4, 1e-4, 0.36 * 0.01 + 1e-4]), (K, 1, 1))
    S[:, 3, 0] = S[:, 0, 3] = 0.6 * 0.01  # d(half angle)/dt = 0.6
    t = np.linspace(0, 1, 21)
    m, C = gmr(out, np.full(K, 1 / K), mu, S, t)
    half = np.linalg.norm(qlog(m), axis=1)
    assert np.allclose(half, 0.6 * t, atol=1e-3)
    assert np.allclose(np.linalg.norm(m, axis=1), 1.0)
    assert np.all(np.linalg.eigvalsh(C) > 0)
    # sign-flipped component means give the same rotations
    mu2 = mu.copy()
    mu2[::2, 1:] *= -1
    m2, C2 = gmr(out, np.full(K, 1 / K), mu2, S, t)
    rel = qlog(qmul(qconj(m), m2))
    assert np.allclose(rel, 0, atol=1e-12) and np.allclose(C2, C, atol=1e-12)
