"""Task-parameterized Gaussian mixture model, fitted by EM in tangent spaces.

One mixture per task frame over the data seen from that frame; all frames share the priors and
the responsibilities (the E-step multiplies the frames' likelihoods). The first block of the
manifold is time, the input of the regression.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from flexauto.errors import PbdError
from flexauto.pbd.estimator import CovarianceEstimator, effective_demos
from flexauto.pbd.frames import TaskFrame
from flexauto.pbd.gmr import gmr
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.product import gaussian_product

__all__ = ["TPGMM"]


def _kbins_responsibilities(X: np.ndarray, K: int) -> np.ndarray:
    """k-bins: equal-count slices of the points sorted by time, as responsibilities.

    Args:
        X: The points seen from each frame (block 0, column 0 is time).  # (P, N, A)
        K: Number of Gaussians.

    Returns:
        One-hot responsibilities.  # (N, K)
    """
    N = X.shape[1]
    order = np.argsort(X[0, :, 0], kind="stable")
    gamma = np.zeros((N, K))
    for k, idx in enumerate(np.array_split(order, K)):
        gamma[idx, k] = 1.0
    return gamma


def _regularisation(X: np.ndarray, manifold: Manifold, reg: float, reg_abs: float) -> np.ndarray:
    """Diagonal added to every covariance: ``reg`` times each tangent dimension's variance
    (floored at 1e-6 of the largest) plus ``reg_abs``, per frame.  # (P, d)
    """
    P, N, _ = X.shape
    regs = np.empty((P, manifold.tangent_dim))
    for j in range(P):
        g = manifold.mean(X[j], np.full((1, N), 1.0 / N), X[j, :1], iters=20)
        var = np.var(manifold.log(g, X[j]), axis=0)
        regs[j] = reg * np.maximum(var, 1e-6 * var.max()) + reg_abs
    return regs


def _m_step(
    X: np.ndarray,
    manifold: Manifold,
    gamma: np.ndarray,
    ids: np.ndarray | None,
    estimator: CovarianceEstimator | None,
    regs: np.ndarray,
    means: np.ndarray,
    L: np.ndarray,
    covs: np.ndarray,
    first: bool,
) -> np.ndarray:
    """One M-step: updates ``means``, ``L`` and ``covs`` in place, returns the priors (K,).

    Args:
        X: The points seen from each frame.  # (P, N, A)
        gamma: Responsibilities.  # (N, K)
        ids: Demonstration index of every point (for the estimator), or None.  # (N,)
        estimator: Local covariance estimator; None: plain EM.
        regs: Diagonal added to every covariance, per frame.  # (P, d)
        means: Component means per frame, updated.  # (P, K, A)
        L: Logs of the points at the means, recomputed at the new means.  # (P, K, N, d)
        covs: Covariances per frame, recomputed.  # (P, K, d, d)
        first: The first pass: a full weighted Karcher mean from ``means`` (else one
            Gauss-Newton step of it from the current ``L``).
    """
    nk = gamma.sum(axis=0) + 1e-300
    priors = nk / X.shape[1]
    W = (gamma / nk).T  # (K, N)
    n_eff = effective_demos(gamma, ids) if estimator is not None else nk
    for j in range(X.shape[0]):
        if first:
            means[j] = manifold.mean(X[j], W, means[j], iters=30)
        else:  # one Gauss-Newton step of the weighted Karcher mean per EM iteration
            means[j] = manifold.exp(means[j], np.einsum("kn,knd->kd", W, L[j]))
        L[j] = manifold.log_all(means[j], X[j])
        covs[j] = np.swapaxes(L[j] * W[:, :, None], 1, 2) @ L[j]
        if estimator is not None:
            covs[j] = estimator.apply(covs[j], n_eff, manifold)
        covs[j] += np.diag(regs[j])[None]
    return priors


def _e_step(priors: np.ndarray, L: np.ndarray, covs: np.ndarray) -> tuple[np.ndarray, float]:
    """Responsibilities (N, K) and the log-likelihood [nats] of the points.

    Args:
        priors: Component priors.  # (K,)
        L: Logs of the points at the means, per frame.  # (P, K, N, d)
        covs: Covariances per frame.  # (P, K, d, d)
    """
    P = L.shape[0]
    logp = np.log(priors)[None, :] + sum(_log_gauss(L[j], covs[j]).T for j in range(P))
    top = logp.max(axis=1, keepdims=True)
    lse = top[:, 0] + np.log(np.exp(logp - top).sum(axis=1))
    return np.exp(logp - lse[:, None]), float(lse.sum())


def _log_gauss(L: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Log densities of tangent vectors ``L (K, N, d)`` under ``N(0, cov (K, d, d))``."""
    try:
        C = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError as exc:
        raise PbdError(f"a covariance lost positive definiteness during EM ({exc})") from exc
    Ci = np.linalg.inv(C)  # (K, d, d)
    z = L @ np.swapaxes(Ci, -1, -2)  # (K, N, d)
    logdet = 2.0 * np.log(np.diagonal(C, axis1=-2, axis2=-1)).sum(axis=-1)  # (K,)
    d = L.shape[-1]
    return -0.5 * (np.sum(z * z, axis=-1) + logdet[:, None] + d * np.log(2.0 * np.pi))


def _fit_inputs(
    data: np.ndarray, manifold: Manifold, components: int, demo_ids: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """``TPGMM.fit``'s inputs checked: the points ``(P, N, A)`` and the demo ids ``(N,)``."""
    X = np.asarray(data, dtype=float)
    _, N, A = X.shape
    if manifold.ambient_dim != A:
        raise PbdError(f"data has {A} columns, the manifold needs {manifold.ambient_dim}")
    if not 1 <= components <= N // 2:
        raise PbdError(f"components={components} must be between 1 and {N // 2} for N={N}")
    ids = None if demo_ids is None else np.asarray(demo_ids, dtype=int).reshape(-1)
    if ids is not None and (ids.size != N or ids.min() < 0):
        raise PbdError(f"demo_ids has {ids.size} entries, need {N} non-negative indices")
    return X, ids


@dataclass(frozen=True, eq=False)
class TPGMM:
    """A fitted TP-GMM.

    Attributes:
        manifold: Manifold of one data point, time block first.
        priors: Mixing weights.  # (K,)
        means: Component means in every frame.  # (P, K, A)
        covariances: Component covariances (tangent space at the mean).  # (P, K, d, d)
        log_likelihood: Total log-likelihood of the training data [nats].
        n_iter: EM iterations used.
        n_samples: Training points ``N``.
        converged: Whether EM met its tolerance (``False``: it stopped at ``max_iter``).
        n_demos: Independent demonstrations behind the data (``n_samples`` when unknown).
    """

    manifold: Manifold
    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    log_likelihood: float = float("nan")
    n_iter: int = 0
    n_samples: int = 0
    converged: bool = True
    n_demos: int = 0

    @property
    def n_components(self) -> int:
        return int(self.priors.size)

    @property
    def n_frames(self) -> int:
        return int(self.means.shape[0])

    @property
    def n_parameters(self) -> int:
        """Free parameters: priors, and a mean and covariance per component and frame."""
        d = self.manifold.tangent_dim
        return self.n_components - 1 + self.n_components * self.n_frames * (d + d * (d + 1) // 2)

    @property
    def bic(self) -> float:
        """Bayesian information criterion (smaller is better).

        The penalty counts independent demonstrations (``n_demos``) where they are known, not
        the strongly correlated samples within them; the likelihood is rescaled to the same
        count (``log L * n_demos / n_samples``).
        """
        n = self.n_demos or self.n_samples
        ll = self.log_likelihood * n / max(self.n_samples, 1)
        return -2.0 * ll + self.n_parameters * np.log(max(n, 1))

    @classmethod
    def fit(
        cls,
        data: np.ndarray,
        manifold: Manifold,
        components: int,
        reg: float = 1e-5,
        reg_abs: float = 0.0,
        max_iter: int = 200,
        tol: float = 1e-6,
        estimator: CovarianceEstimator | None = None,
        demo_ids: np.ndarray | None = None,
    ) -> TPGMM:
        """Fit by EM with k-bins initialisation over time.

        Args:
            data: The training points seen from each frame.  # (P, N, A)
            manifold: Manifold of a point (block 0 is time).
            components: Number of Gaussians ``K``.
            reg: Covariance regularisation, relative to each tangent dimension's data variance,
                added after every M-step.
            reg_abs: Absolute regularisation added to every diagonal entry as well.
            max_iter: Most EM iterations.
            tol: Stop when the mean log-likelihood per point changes by less [nats].
            estimator: How the local covariances are estimated from the weighted samples
                (:class:`~flexauto.pbd.estimator.CovarianceEstimator`); ``None``: plain EM.
            demo_ids: Demonstration index of every point (``(N,)`` ints), for the effective
                number of demonstrations per component and the BIC penalty.
        """
        X, ids = _fit_inputs(data, manifold, components, demo_ids)
        P, N, _ = X.shape
        K, d = components, manifold.tangent_dim
        gamma = _kbins_responsibilities(X, K)
        means = np.repeat(X[:, :1, :], K, axis=1)  # (P, K, A) starting points
        regs = _regularisation(X, manifold, reg, reg_abs)
        covs = np.empty((P, K, d, d))
        priors = np.full(K, 1.0 / K)
        L = np.empty((P, K, N, d))  # logs of the data at the current means
        ll_prev, ll, it, converged = -np.inf, -np.inf, 0, False
        for it in range(1, max_iter + 1):
            # M-step (the first pass uses the k-bins responsibilities)
            priors = _m_step(X, manifold, gamma, ids, estimator, regs, means, L, covs, it == 1)
            gamma, ll = _e_step(priors, L, covs)
            if abs(ll - ll_prev) < tol * N:
                converged = True
                break
            ll_prev = ll
        n_demos = N if ids is None else int(np.unique(ids).size)
        return cls(manifold, priors, means, covs, ll, it, N, converged, n_demos)

    @classmethod
    def fit_auto(
        cls,
        data: np.ndarray,
        manifold: Manifold,
        candidates: Sequence[int],
        progress: Callable[[TPGMM], None] | None = None,
        reg: float = 1e-5,
    ) -> TPGMM:
        """Fit every count in ``candidates`` and keep the smallest BIC.

        ``progress`` is called with each fitted candidate.
        """
        if not candidates:
            raise PbdError("no candidate component count for 'auto'")
        models = []
        for k in candidates:
            models.append(cls.fit(data, manifold, k, reg=reg))
            if progress is not None:
                progress(models[-1])
        return min(models, key=lambda m: m.bic)

    def regress(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """GMR on time in every frame.

        Returns:
            Local means ``(P, T, A_out)`` and covariances ``(P, T, d, d)``.
        """
        _, out = self.manifold.split(1)
        res = [
            gmr(out, self.priors, self.means[j], self.covariances[j], t)
            for j in range(self.n_frames)
        ]
        return np.stack([r[0] for r in res]), np.stack([r[1] for r in res])

    def reproduce(
        self,
        frames: Sequence[TaskFrame],
        t: np.ndarray,
        condition: Callable[[int, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
        | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Trajectory for new frames.

        Args:
            frames: One frame per model frame, in order.
            t: Query times (same scale as training, e.g. [0, 1]).  # (T,)
            condition: ``condition(j, mu, sigma)`` gives frame ``j``'s local GMR means
                ``(T, A_out)`` and covariances ``(T, d, d)`` for this situation before the
                product (e.g. :meth:`~flexauto.pbd.context.FrameContext.condition`); ``None``:
                as regressed.

        Returns:
            Fused mean ``(T, A_out)`` and covariance ``(T, d, d)``, and the per-frame world
            Gaussians ``(P, T, A_out)``, ``(P, T, d, d)`` before the product.
        """
        if len(frames) != self.n_frames:
            raise PbdError(f"model has {self.n_frames} frames, got {len(frames)}")
        _, out = self.manifold.split(1)
        mu_l, sig_l = self.regress(np.asarray(t, dtype=float))
        if condition is not None:
            cond = [condition(j, mu_l[j], sig_l[j]) for j in range(self.n_frames)]
            mu_l, sig_l = np.stack([c[0] for c in cond]), np.stack([c[1] for c in cond])
        world = [f.to_world(out, mu_l[j], sig_l[j]) for j, f in enumerate(frames)]
        mu_w = np.stack([w[0] for w in world])
        sig_w = np.stack([w[1] for w in world])
        mu, sigma = gaussian_product(out, mu_w, sig_w)
        return mu, sigma, mu_w, sig_w

    def __repr__(self) -> str:
        return (
            f"TPGMM(components={self.n_components}, frames={self.n_frames}, "
            f"manifold={self.manifold.kinds}/{self.manifold.sizes}, "
            f"log_likelihood={self.log_likelihood:.6g}, n_iter={self.n_iter})"
        )
