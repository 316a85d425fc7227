"""Choosing the number of Gaussians: BIC with a held-out check."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexauto.demos import DemoSet
from flexauto.pbd.manifold import Manifold
from flexauto.pbd.model import project_demos
from flexauto.pbd.selection import path_rms, select_components

DOOR = Path(__file__).resolve().parents[1] / "scenes" / "door" / "demos"


def test_path_rms() -> None:
    s = np.linspace(0, 1, 50)[:, None]
    a = np.hstack([s, 0 * s, 0 * s])
    assert path_rms(a, a) == 0.0
    assert np.isclose(path_rms(a, a + np.array([0, 0.003, 0])), 0.003)
    # timing does not matter, only the path: a resampled copy is at distance 0
    b = np.hstack([s**2, 0 * s, 0 * s])
    assert path_rms(a, b) < 1e-12
    # a path that stops half way is penalised (both directions are measured)
    assert path_rms(a, a[:25]) > 0.1


def test_select_components() -> None:
    demos = DemoSet.from_folder(DOOR, samples=120)
    man = Manifold.pose()
    data = project_demos(demos, man)
    seen = []
    sel = select_components(demos, data, man, (4, 6, 8), project_demos, progress=seen.append)
    assert [m.n_components for m in seen] == [4, 6, 8]
    best = min(sel.bic, key=sel.bic.__getitem__)
    if best == 8:  # the largest count: nothing larger to check
        assert sel.heldout == {} and sel.model.n_components == 8
    sel = select_components(demos, data, man, (12, 14, 16), project_demos)
    best = min(sel.bic, key=sel.bic.__getitem__)
    larger = [k for k in (12, 14, 16) if k > best]
    assert set(sel.heldout) == ({best, *larger} if larger else set())
    h = sel.heldout
    k = sel.model.n_components
    assert k == best or (k in larger and h[k] < 0.9 * h[best])
    assert all(0 < v < 0.01 for v in h.values())  # held-out path errors of a few mm
