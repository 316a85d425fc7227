"""The local covariance estimator: effective demonstrations, shrinkage, floor, structure."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from flexauto.pbd.estimator import CovarianceEstimator, effective_demos
from flexauto.pbd.manifold import Manifold

MAN = Manifold.pose()  # time, R^3, S^3 -> 7 tangent coordinates


def _random_cov(rng: np.random.Generator, k: int = 3, d: int = 7) -> np.ndarray:
    A = rng.normal(size=(k, d, 2 * d))
    return A @ np.swapaxes(A, -1, -2) / (2 * d)


def test_effective_demos() -> None:
    ids = np.repeat(np.arange(4), 10)
    gamma = np.zeros((40, 2))
    gamma[:, 0] = 1.0  # spread evenly over 4 demonstrations
    gamma[:10, 1] = 1.0  # all in one demonstration
    assert np.allclose(effective_demos(gamma, ids), [4.0, 1.0])
    assert np.allclose(effective_demos(gamma, None), [40.0, 10.0])  # points counted


def test_full_is_plain_em() -> None:
    cov = _random_cov(np.random.default_rng(0))
    assert np.allclose(CovarianceEstimator.full().apply(cov, np.full(3, 5.0), MAN), cov)


def test_time_regression_is_kept_and_floor_added() -> None:
    cov = _random_cov(np.random.default_rng(1))
    est = CovarianceEstimator()
    out = est.apply(cov, np.array([1.0, 6.0, 100.0]), MAN)
    assert np.allclose(out[:, 0, :], cov[:, 0, :])  # time row: the GMR gain is unchanged
    floor = est.floor(MAN)
    assert np.allclose(floor[1:4], 1e-6) and np.allclose(floor[4:7], (0.5 * np.deg2rad(1.0)) ** 2)
    # the conditional covariance (spread about the mean) is the shrunk residual + floor
    res = cov[:, 1:, 1:] - cov[:, 1:, :1] @ cov[:, :1, 1:] / cov[:, :1, :1]
    res_out = out[:, 1:, 1:] - out[:, 1:, :1] @ out[:, :1, 1:] / out[:, :1, :1]
    n = np.array([1.0, 6.0, 100.0])[:, None, None]
    want = (n * res + 4.0 * np.einsum("kii->ki", res)[:, :, None] * np.eye(6)) / (n + 4.0)
    assert np.allclose(res_out, want + np.diag(floor[1:]))


def test_blocks_remove_position_rotation_coupling() -> None:
    cov = _random_cov(np.random.default_rng(2))
    est = CovarianceEstimator(blocks=True, prior_demos=0.0, position_noise=0.0, rotation_noise=0.0)
    out = est.apply(cov, np.full(3, 6.0), MAN)
    res = out[:, 1:, 1:] - out[:, 1:, :1] @ out[:, :1, 1:] / out[:, :1, :1]
    assert np.allclose(res[:, :3, 3:], 0.0) and not np.allclose(res[:, :3, :3], 0.0)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 10.0), st.floats(1.0, 50.0), st.booleans())
def test_estimate_stays_positive_definite(seed: int, nu: float, n: float, blocks: bool) -> None:
    """A small shrinkage can only raise the smallest variance of the residual."""
    cov = _random_cov(np.random.default_rng(seed))
    est = CovarianceEstimator(blocks=blocks, prior_demos=nu)
    out = est.apply(cov, np.full(3, n), MAN)
    assert np.all(np.linalg.eigvalsh(out) > 0.0)
    assert np.allclose(out, np.swapaxes(out, -1, -2))
