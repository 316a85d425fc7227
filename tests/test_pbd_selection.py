"""Choosing the number of Gaussians on held-out demonstrations; the search never ends silently."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.demos import DemoSet
from flexauto.errors import PbdError
from flexauto.pbd.estimator import CovarianceEstimator
from flexauto.pbd.model import TaskModel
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


@pytest.fixture(scope="module")
def door() -> DemoSet:
    return DemoSet.from_folder(DOOR, samples=80)


def _fit(d: DemoSet, k: int) -> TaskModel:
    return TaskModel.fit(d, components=k, estimator=CovarianceEstimator())


def test_select_components_scores_held_out_demos(door: DemoSet) -> None:
    seen: list[tuple[int, float]] = []
    sel = select_components(
        door, _fit, (2, 4, 6), limit=24, progress=lambda k, s: seen.append((k, s))
    )
    assert [k for k, _ in seen][:3] == [2, 4, 6]
    assert set(sel.scores) == {k for k, _ in seen}
    best = min(sel.scores.values())
    assert sel.scores[sel.components] <= 1.05 * best  # within the parsimony margin
    assert sel.components == min(k for k, v in sel.scores.items() if v <= 1.05 * best)
    assert all(0 < v < 0.2 for v in sel.scores.values()) and best < 0.01  # mm at the best
    assert sel.folds == (0, 1, 2) and len(sel.heldout[sel.components]) == 3
    # a best at the largest candidate is extended, never returned silently
    if max(sel.scores, key=lambda k: -sel.scores[k]) == 6:
        assert max(sel.scores) > 6


def test_range_end_is_said(door: DemoSet) -> None:
    """With the limit at the top of the range and the error still falling, the note says so."""
    sel = select_components(door, _fit, (1, 2), limit=2)
    assert sel.scores[2] < sel.scores[1]  # 2 Gaussians beat 1 on the door wipe
    assert sel.components == 2 and sel.at_range_end
    assert "largest count allowed (2" in sel.note and "--components" in sel.note
    model = TaskModel.fit(
        door, components="auto", candidates=(1, 2), estimator=CovarianceEstimator()
    )
    assert model.n_components > 2  # the search went past (1, 2): the error kept falling
    at_end = model.report["selection"]["at_range_end"]
    assert any("largest count allowed" in n for n in model.notes) == at_end


def test_auto_extends_past_the_candidates(door: DemoSet) -> None:
    sel = select_components(door, _fit, (2, 3), limit=40)
    assert max(sel.scores) > 3 and not sel.at_range_end and sel.note == ""


def test_two_demonstrations_use_bic_and_say_so() -> None:
    two = DemoSet.from_folder(DOOR, samples=60)
    two = type(two)(two.demos[:2], two.frame_names, two.extra_names, two.folder)
    sel = select_components(two, _fit, (2, 3), limit=12)
    assert (
        sel.scores == {}
        and set(sel.bic) == {2, 3}
        and "too few to choose the number of Gaussians on held-out" in sel.note
    )


def test_no_candidate_in_range(door: DemoSet) -> None:
    with pytest.raises(PbdError, match=r"no candidate component count in \[50\]"):
        select_components(door, _fit, (50,), limit=12)


def test_folds_mapped_elsewhere_choose_and_score_the_same(door: DemoSet) -> None:
    from flexauto.pbd.selection import folds_mapped_by
    from flexauto.synthesis.scene_prefetch import fork_map

    plain = select_components(door, _fit, (2, 3), limit=40)
    given: list[list[int]] = []

    def recording(fn, folds):  # type: ignore[no-untyped-def]
        given.append(list(folds))
        return fork_map(fn, folds)

    with folds_mapped_by(recording):
        mapped = select_components(door, _fit, (2, 3), limit=40)
    assert given and all(f == list(plain.folds) for f in given)  # every fold, in order
    assert mapped.scores == plain.scores and mapped.components == plain.components
    assert mapped.heldout == plain.heldout  # every held-out figure, bit for bit
    select_components(door, _fit, (2,), limit=2)  # outside the block: no map
    assert len(given) == len(plain.scores) - 1  # (2, 3) in one call, then one per extension
