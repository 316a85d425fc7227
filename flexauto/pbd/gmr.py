"""Gaussian mixture regression on time, on a product manifold.

For every time step each component gives a conditional Gaussian in the tangent space at its
output mean; the mixture of these is summarised by one Gaussian: its mean is the weighted
Karcher mean of the conditional means (found iteratively), its covariance the weighted sum of
the conditional covariances transported to that mean plus the spread of the conditional means
around it (the between-component term).
"""

from __future__ import annotations

import numpy as np

from flexauto.pbd.manifold import Manifold

__all__ = ["gmr", "time_weights"]


def time_weights(priors: np.ndarray, mu_t: np.ndarray, var_t: np.ndarray, t: np.ndarray):
    """Responsibilities ``h (T, K)`` of the components for the inputs ``t (T,)``."""
    logp = (
        np.log(priors)[None, :]
        - 0.5 * (t[:, None] - mu_t[None, :]) ** 2 / var_t[None, :]
        - 0.5 * np.log(2.0 * np.pi * var_t)[None, :]
    )
    logp -= logp.max(axis=1, keepdims=True)
    h = np.exp(logp)
    return h / h.sum(axis=1, keepdims=True)


def gmr(
    out: Manifold,
    priors: np.ndarray,
    means: np.ndarray,
    covariances: np.ndarray,
    t: np.ndarray,
    iters: int = 10,
) -> tuple[np.ndarray, np.ndarray]:
    """Condition a mixture over ``time x out`` on time.

    Args:
        out: Manifold of the output blocks (everything but the leading time block).
        priors: Mixing weights.  # (K,)
        means: Component means, time first.  # (K, 1 + A_out)
        covariances: Component covariances, time first.  # (K, 1 + d_out, 1 + d_out)
        t: Query times.  # (T,)
        iters: Most iterations of the mean.

    Returns:
        Means ``(T, A_out)`` and covariances ``(T, d_out, d_out)``.
    """
    t = np.asarray(t, dtype=float)
    mu_t, mu_o = means[:, 0], means[:, 1:]
    s_tt = covariances[:, 0, 0]  # (K,)
    s_ot = covariances[:, 1:, 0]  # (K, d)
    s_oo = covariances[:, 1:, 1:]  # (K, d, d)
    h = time_weights(priors, mu_t, s_tt, t)  # (T, K)
    gain = s_ot / s_tt[:, None]  # (K, d)
    delta = gain[None, :, :] * (t[:, None, None] - mu_t[None, :, None])  # (T, K, d)
    x_hat = out.exp(mu_o[None, :, :], delta)  # (T, K, A)
    cond = s_oo - gain[:, :, None] * s_ot[:, None, :]  # (K, d, d)
    m = x_hat[np.arange(t.size), np.argmax(h, axis=1)]  # (T, A)
    for _ in range(iters if out.has_sphere() else 1):
        u = out.log(m[:, None, :], x_hat)  # (T, K, d)
        step = np.einsum("tk,tkd->td", h, u)
        m = out.exp(m, step)
        if np.max(np.abs(step)) < 1e-12:
            break
    u = out.log(m[:, None, :], x_hat)  # (T, K, d)
    ubar = np.einsum("tk,tkd->td", h, u)
    if out.has_sphere():
        P = out.transport(mu_o[None, :, :], m[:, None, :])  # (T, K, d, d)
        cond_m = P @ cond[None] @ np.swapaxes(P, -1, -2)
    else:
        cond_m = np.broadcast_to(cond[None], (t.size, *cond.shape))
    sigma = np.einsum("tk,tkij->tij", h, cond_m + u[..., :, None] * u[..., None, :])
    sigma -= ubar[:, :, None] * ubar[:, None, :]
    return m, 0.5 * (sigma + np.swapaxes(sigma, -1, -2))
