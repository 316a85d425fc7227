"""Product of Gaussians on a product manifold (iterative, in the tangent space of the result).

Euclidean case: ``Λ = Σ_j Σ_j⁻¹``, ``μ = Λ⁻¹ Σ_j Σ_j⁻¹ μ_j``. On a manifold the same equation is
solved in the tangent space at the current estimate ``m``: every covariance is parallel
transported from its mean to ``m``, the means enter as ``Log_m(μ_j)``, and ``m`` moves by the
fused step until the step vanishes.
"""

from __future__ import annotations

import numpy as np

from flexauto.errors import PbdError
from flexauto.pbd.manifold import Manifold

__all__ = ["gaussian_product"]


def gaussian_product(
    manifold: Manifold,
    means: np.ndarray,
    covariances: np.ndarray,
    iters: int = 100,
    tol: float = 1e-11,
) -> tuple[np.ndarray, np.ndarray]:
    """Fuse ``P`` Gaussians at each of ``T`` steps.

    Args:
        manifold: Manifold of the means.
        means: Means.  # (P, T, A)
        covariances: Covariances in the tangent space at each mean.  # (P, T, d, d)
        iters: Most iterations (the fixed-point iteration converges linearly; far-apart
            rotations, about 1 rad, need tens of iterations, close ones a few).
        tol: Stop when the largest step coordinate is below this.

    Returns:
        Mean ``(T, A)`` and covariance ``(T, d, d)`` of the product.
    """
    means = np.asarray(means, dtype=float)
    covariances = np.asarray(covariances, dtype=float)
    try:
        logdet = np.linalg.slogdet(covariances)[1]  # (P, T)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - shapes are checked by callers
        raise PbdError(f"product of Gaussians: bad covariances ({exc})") from exc
    start = np.argmin(logdet, axis=0)  # the most precise frame at each step
    m = means[start, np.arange(means.shape[1])]  # (T, A)
    lam = np.zeros_like(covariances[0])
    for it in range(iters if manifold.has_sphere() else 1):
        if manifold.has_sphere():
            Pm = manifold.transport(means, m[None])  # (P, T, d, d)
            cov_m = Pm @ covariances @ np.swapaxes(Pm, -1, -2)
        else:
            cov_m = covariances
        prec = np.linalg.inv(cov_m)  # (P, T, d, d)
        lam = prec.sum(axis=0)
        u = manifold.log(m[None], means)  # (P, T, d)
        rhs = np.einsum("ptij,ptj->ti", prec, u)
        step = np.linalg.solve(lam, rhs[..., None])[..., 0]
        m = manifold.exp(m, step)
        if np.max(np.abs(step)) < tol and it > 0:
            break
    if manifold.has_sphere():
        Pm = manifold.transport(means, m[None])
        lam = np.linalg.inv(Pm @ covariances @ np.swapaxes(Pm, -1, -2)).sum(axis=0)
    sigma = np.linalg.inv(lam)
    return m, 0.5 * (sigma + np.swapaxes(sigma, -1, -2))
