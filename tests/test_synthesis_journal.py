"""What a synthesis journal belongs to: ``--resume`` reuses outcomes of the same inputs only."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from flexauto.errors import SynthesisError
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Elimination
from flexauto.synthesis.journal import Journal, inputs_digest, read_journal
from flexauto.synthesis.pipeline import _run_id
from flexauto.synthesis.task import SynthesisTask


@pytest.fixture(scope="module")
def door() -> SynthesisTask:
    return SynthesisTask.from_scene("door")


@pytest.fixture(scope="module")
def paper() -> ModuleSet:
    return ModuleSet.load("lwa4p_paper", ee="pen")


def test_digest_follows_the_content_not_the_names(door: SynthesisTask, paper: ModuleSet) -> None:
    # the journal named the run by task and set names only: `--resume` over the door task
    # reproduced for other frames (same name 'door') reused the other trajectory's outcomes
    # (a ranked duration of 5.08 s where a fresh run gives 4.60 s)
    base = inputs_digest(paper, [door])
    assert inputs_digest(paper, [replace(door)]) == base
    moved = replace(door, position=np.asarray(door.position) + np.array([0.001, 0.0, 0.0]))
    assert inputs_digest(paper, [moved]) != base
    assert inputs_digest(paper, [replace(door, required_dof=6)]) != base
    fewer = replace(paper, counts={**paper.counts, "link350": 4})
    assert inputs_digest(fewer, [door]) != base
    assert inputs_digest(paper, [door, moved]) != base  # a context is an input too
    # rules hold sets: the digest must not depend on their iteration (hash) order
    a = replace(paper, rules=replace(paper.rules, first=frozenset(["base", "joint", "link"])))
    b = replace(paper, rules=replace(paper.rules, first=frozenset(["link", "joint", "base"])))
    assert inputs_digest(a, [door]) == inputs_digest(b, [door]) != base


def test_resume_refuses_the_journal_of_other_inputs(
    door: SynthesisTask, paper: ModuleSet, tmp_path: Path
) -> None:
    path = tmp_path / "out.partial.jsonl"
    log = Journal(path, _run_id(door, paper, "time", ()), append=False)
    log.record(Elimination("base,pb145,pb115,link350,pb145,pen", "kinematic+static", "x"))
    log.close()
    assert len(read_journal(path, _run_id(door, paper, "time", ()))) == 1
    moved = replace(door, position=np.asarray(door.position) + np.array([0.05, 0.0, 0.0]))
    with pytest.raises(SynthesisError, match=r"another run \(inputs: the trajectory, task "
                       r"settings, scene or module data differ\)"):  # fmt: skip
        read_journal(path, _run_id(moved, paper, "time", ()))
    with pytest.raises(SynthesisError, match=r"objective 'time', this run 'energy'"):
        read_journal(path, _run_id(door, paper, "energy", ()))


def test_a_journal_without_an_inputs_digest_is_refused_as_such(
    door: SynthesisTask, paper: ModuleSet, tmp_path: Path
) -> None:
    path = tmp_path / "old.partial.jsonl"
    old = {k: v for k, v in _run_id(door, paper, "time", ()).items() if k != "inputs"}
    Journal(path, old, append=False).close()
    with pytest.raises(SynthesisError, match="written before journals held a digest"):
        read_journal(path, _run_id(door, paper, "time", ()))
