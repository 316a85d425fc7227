"""TP-GMM fitted by EM: Calinon's classic set, BIC, input checks."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from flexauto.errors import PbdError
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.frames import TaskFrame
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.tpgmm import TPGMM

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "tpgmm_calinon" / "Data01.mat"
if not DATA.exists():  # a checkout next to ../shared, or the shared folder of the workspace
    DATA = Path("/work/shared/data/tpgmm_calinon/Data01.mat")
M = Manifold.euclidean(1, 2)


@pytest.fixture(scope="module")
def calinon() -> tuple[np.ndarray, list[list[TaskFrame]], list[np.ndarray]]:
    if not DATA.exists():
        pytest.skip(f"Calinon's data set not found at {DATA}")
    import scipy.io

    s = scipy.io.loadmat(DATA, squeeze_me=False, struct_as_record=False)["s"]
    frames, demos, local = [], [], []
    for n in range(s.shape[1]):
        D = s[0, n].Data0.T  # (200, 3): t, x1, x2
        fr = [TaskFrame.from_affine(p.A, p.b.ravel()) for p in s[0, n].p[0]]
        frames.append(fr)
        demos.append(D)
        local.append(np.stack([f.to_local(M, D) for f in fr]))
    return np.concatenate(local, axis=1), frames, demos


def test_calinon_start_and_end_points(calinon) -> None:
    data, frames, demos = calinon
    model = TPGMM.fit(data, M, 3, reg=0.0, reg_abs=1e-5)
    errs = []
    for fr, D in zip(frames, demos, strict=True):
        mu, sigma, _, _ = model.reproduce(fr, D[:, 0])
        errs += [np.linalg.norm(mu[0] - D[0, 1:]), np.linalg.norm(mu[-1] - D[-1, 1:])]
        assert np.all(np.linalg.eigvalsh(sigma) > 0)
    assert np.mean(errs) < 0.05  # the plain EM reference reaches 0.040 (SOURCE.md)
    assert model.n_iter < 200 and np.isfinite(model.log_likelihood)
    assert "components=3, frames=2" in repr(model)


def test_em_improves_the_likelihood(calinon) -> None:
    data, _, _ = calinon
    lls = [TPGMM.fit(data, M, 4, max_iter=n, tol=0.0).log_likelihood for n in (1, 3, 10, 30)]
    assert all(b >= a - 1e-6 for a, b in itertools.pairwise(lls))


def test_bic_auto(calinon) -> None:
    data, _, _ = calinon
    models = {k: TPGMM.fit(data, M, k) for k in (2, 3, 4, 5)}
    best = TPGMM.fit_auto(data, M, [2, 3, 4, 5])
    assert best.n_components == min(models, key=lambda k: models[k].bic)
    assert models[3].n_parameters == 2 + 3 * 2 * (3 + 6)


def test_fit_errors() -> None:
    with pytest.raises(PbdError, match="components=0 must be between 1 and 5"):
        TPGMM.fit(np.zeros((1, 10, 3)), M, 0)
    with pytest.raises(PbdError, match="data has 4 columns, the manifold needs 3"):
        TPGMM.fit(np.zeros((1, 10, 4)), M, 2)


def test_leave_one_out_not_worse_than_plain_em(calinon) -> None:
    """Calinon's set, each demonstration left out: the default estimator is no worse than EM.

    Measured: plain EM 0.365, shrinkage + floor 0.265 (RMS over the four folds, K=3).
    """
    data, frames, demos = calinon
    n = len(demos)
    per = data.shape[1] // n

    def loo(estimator: CovarianceEstimator | None) -> float:
        errs = []
        for i in range(n):
            keep = np.concatenate([np.arange(j * per, (j + 1) * per) for j in range(n) if j != i])
            ids = np.repeat(np.arange(n - 1), per)
            m = TPGMM.fit(data[:, keep], M, 3, estimator=estimator, demo_ids=ids)
            mu = m.reproduce(frames[i], demos[i][:, 0])[0]
            errs.append(np.mean(np.sum((mu - demos[i][:, 1:]) ** 2, axis=1)))
        return float(np.sqrt(np.mean(errs)))

    plain, ours = loo(None), loo(CovarianceEstimator())
    assert ours <= 1.1 * plain and 0.2 < ours < 0.3 and 0.3 < plain < 0.45
