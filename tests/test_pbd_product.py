"""Product of Gaussians: Euclidean closed form, symmetry, and the Riemannian case."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.geometry import qexp, qlog, qmul
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.product import gaussian_product

POSE = Manifold.pose(time=False)  # R^3 x S^3


def _spd(rng: np.random.Generator, d: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T + 0.5 * np.eye(d))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.integers(2, 4))
def test_euclidean_closed_form(seed: int, P: int) -> None:
    rng = np.random.default_rng(seed)
    E = Manifold.euclidean(3)
    mu = rng.normal(size=(P, 1, 3))
    cov = np.stack([_spd(rng, 3)[None] for _ in range(P)])
    m, S = gaussian_product(E, mu, cov)
    lam = sum(np.linalg.inv(cov[j, 0]) for j in range(P))
    expect = np.linalg.solve(lam, sum(np.linalg.solve(cov[j, 0], mu[j, 0]) for j in range(P)))
    assert np.allclose(m[0], expect, atol=1e-9) and np.allclose(S[0], np.linalg.inv(lam))
    # the order of the factors does not matter
    m2, S2 = gaussian_product(E, mu[::-1], cov[::-1])
    assert np.allclose(m2, m, atol=1e-12) and np.allclose(S2, S, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000))
def test_riemannian_product_properties(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q0 = rng.normal(size=4)
    q0 /= np.linalg.norm(q0)
    base = np.concatenate([rng.normal(size=3), q0])
    mu = POSE.exp(base[None], rng.normal(scale=0.3, size=(2, 6)))[:, None, :]  # (2, 1, 7)
    cov = np.stack([_spd(rng, 6, 0.01)[None] for _ in range(2)])
    m, S = gaussian_product(POSE, mu, cov)
    # stationarity: the precision-weighted tangent residuals at the result cancel
    Pm = POSE.transport(mu, m[None])
    prec = np.linalg.inv(Pm @ cov @ np.swapaxes(Pm, -1, -2))
    res = np.einsum("ptij,ptj->ti", prec, POSE.log(m[None], mu))
    assert np.allclose(res, 0.0, atol=1e-8)
    assert np.all(np.linalg.eigvalsh(S[0]) > 0)
    # a Gaussian times itself: the same mean, half the covariance
    m1, S1 = gaussian_product(POSE, np.repeat(mu[:1], 2, 0), np.repeat(cov[:1], 2, 0))
    assert np.allclose(POSE.log(mu[0], m1), 0.0, atol=1e-10)
    assert np.allclose(S1, cov[0] / 2, atol=1e-12)
    # flipping the sign of an input quaternion changes nothing
    flipped = mu.copy()
    flipped[0, :, 3:] *= -1
    m3, S3 = gaussian_product(POSE, flipped, cov)
    assert np.allclose(POSE.log(m, m3), 0.0, atol=1e-10) and np.allclose(S3, S, atol=1e-10)


def test_precise_factor_dominates() -> None:
    q = np.array([1.0, 0, 0, 0])
    a = np.concatenate([[0.5, 0, 0.3], q])
    b = np.concatenate([[0.6, 0.1, 0.3], qmul(q, qexp(np.array([0, 0, 0.4])))])
    cov = np.stack([np.eye(6)[None] * 1e-6, np.eye(6)[None] * 1.0])
    m, _ = gaussian_product(POSE, np.stack([a[None], b[None]]), cov)
    assert np.linalg.norm(m[0, :3] - a[:3]) < 1e-5
    assert np.linalg.norm(qlog(m[0, 3:])) < 1e-5
