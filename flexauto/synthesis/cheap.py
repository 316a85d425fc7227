"""The cheap stages: rules (the enumerator), DOF and reach.

They look only at module names, through a :class:`ModuleTable` of per-module values (DOF and
the module's share of the reach bound are additive along the chain), so a set with millions of
candidates streams through them at a few microseconds per candidate, in bounded memory.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from flexauto.assembly.assembly import module_length
from flexauto.assembly.enumerate import count_assemblies, iter_assemblies, raw_orderings
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.candidate import Candidate, Elimination, StageOutcome
from flexauto.synthesis.task import SynthesisTask

__all__ = ["DofStage", "ModuleTable", "ReachStage", "RulesStage"]


@dataclass(frozen=True)
class ModuleTable:
    """Per-module values of a set, by module name.

    Attributes:
        dof: Actuated arm joints of each module (0 for tools).
        length: Reach-bound contribution [m] of each module when not first.
        length_first: Contribution when it is the first module (a base) [m].
    """

    dof: dict[str, int]
    length: dict[str, float]
    length_first: dict[str, float]

    @classmethod
    def of(cls, module_set: ModuleSet) -> ModuleTable:
        """Tabulate every module of ``module_set``."""
        dof, length, first = {}, {}, {}
        for name in module_set.counts:
            m = module_set.library[name]
            dof[name] = 0 if m.kind == "eef" else sum(1 for j in m.joints if not j.passive)
            if m.connector("proximal") is not None and (
                m.connector("distal") is not None or m.tcp is not None
            ):
                length[name] = module_length(m, first=False)
            if m.connector("distal") is not None:
                first[name] = module_length(m, first=True)
        return cls(dof, length, first)

    def assembly_dof(self, names: tuple[str, ...]) -> int:
        """DOF of an assembly (equals ``Assembly.dof``)."""
        d = self.dof
        return sum(d[n] for n in names)

    def assembly_reach(self, names: tuple[str, ...]) -> float:
        """Reach bound of an assembly [m] (equals ``Assembly.reach``)."""
        ln = self.length
        return self.length_first[names[0]] + sum(ln[n] for n in names[1:])


class RulesStage:
    """Stage 0: the candidates the set's rules allow (the enumerator of the foundation).

    Args:
        module_set: The set.
    """

    name = "rules"

    def __init__(self, module_set: ModuleSet) -> None:
        self.module_set = module_set

    @property
    def raw_orderings(self) -> int:
        """Orderings of all subsets of the physical modules."""
        return raw_orderings(self.module_set)

    def count(self) -> int:
        """Candidates the rules allow, counted without listing them."""
        return count_assemblies(self.module_set)

    def stream(self) -> Iterator[tuple[str, ...]]:
        """Every allowed candidate, as module names (deterministic order)."""
        return iter_assemblies(self.module_set)

    def apply(self, candidates: Iterable[tuple[str, ...]]) -> StageOutcome:
        """Keep the sequences the rules allow (for externally given candidates)."""
        allowed = set(self.stream())
        survivors, eliminated = [], []
        for names in candidates:
            if tuple(names) in allowed:
                survivors.append(Candidate(tuple(names)))
            else:
                seq = ",".join(names)
                eliminated.append(Elimination(seq, self.name, "violates the set's assembly rules"))
        return StageOutcome(survivors, eliminated)


class DofStage:
    """Stage 1: eliminate assemblies with fewer actuated arm joints than the task needs."""

    name = "dof"

    def __init__(self, table: ModuleTable, task: SynthesisTask) -> None:
        self.table = table
        self.required = task.required_dof

    def reason(self, names: tuple[str, ...]) -> str:
        """Empty if ``names`` passes, else why not."""
        dof = self.table.assembly_dof(names)
        if dof < self.required:
            return f"{dof} DOF < {self.required} required by the task"
        return ""

    def apply(self, candidates: Iterable[Candidate]) -> StageOutcome:
        """Survivors and eliminations of a batch."""
        return _split(self, candidates)


class ReachStage:
    """Stage 2: eliminate assemblies shorter than the distance from the base to a sampled pose."""

    name = "reach"

    def __init__(self, table: ModuleTable, task: SynthesisTask) -> None:
        self.table = table
        p = task.position[task.sample_indices] - task.base_pose.translation
        d = np.linalg.norm(p, axis=1)
        k = int(np.argmax(d))
        self.distance = float(d[k])
        self.step = int(task.sample_indices[k])
        self.time = float(task.t[self.step])

    def reason(self, names: tuple[str, ...]) -> str:
        """Empty if ``names`` passes, else why not."""
        reach = self.table.assembly_reach(names)
        if reach < self.distance:
            return (
                f"reach {reach:.3f} m < {self.distance:.3f} m from the base to the pose at "
                f"t={self.time:.3f} s (step {self.step})"
            )
        return ""

    def apply(self, candidates: Iterable[Candidate]) -> StageOutcome:
        """Survivors and eliminations of a batch."""
        return _split(self, candidates)


def _split(stage: DofStage | ReachStage, candidates: Iterable[Candidate]) -> StageOutcome:
    return StageOutcome.by_reason(candidates, stage.name, lambda c: stage.reason(c.names))
