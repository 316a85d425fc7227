"""Ranking the feasible assemblies: by execution time (the paper's criterion) or another objective.

``time``: duration of the time-optimal trajectory [s]; ``energy``: ``∫ Σ |τ q̇| dt`` [J] from
the MuJoCo torques (the module data carry no motor constants, so no copper losses are added);
``modules``: number of modules; ``mass``: total mass [kg]. Ties break by duration, then by the
assembly string, so the ranking is deterministic.
"""

from __future__ import annotations

from typing import NamedTuple

from flexauto.errors import SynthesisError
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.candidate import Candidate

__all__ = ["OBJECTIVES", "RankEntry", "objective_value", "rank", "rank_key"]

OBJECTIVES = {"time": "s", "energy": "J", "modules": "modules", "mass": "kg"}


class RankEntry(NamedTuple):
    """One line of the ranking.

    Attributes:
        assembly: The assembly string.
        value: Its objective value (unit from :data:`OBJECTIVES`).
        duration: Execution time of its trajectory [s].
    """

    assembly: str
    value: float
    duration: float


def objective_value(cand: Candidate, objective: str, library: ModuleLibrary) -> float:
    """The value of ``objective`` for a feasible candidate (smaller is better).

    Raises:
        SynthesisError: Unknown objective.
    """
    if objective == "time":
        return float(cand.metrics["duration"])
    if objective == "energy":
        return float(cand.metrics["energy"])
    if objective == "modules":
        return float(len(cand.names))
    if objective == "mass":
        return float(sum(library[n].mass for n in cand.names))
    raise SynthesisError(f"objective {objective!r}; choose one of {sorted(OBJECTIVES)}")


def rank(candidates: list[Candidate], objective: str, library: ModuleLibrary) -> list[RankEntry]:
    """Feasible candidates best first."""
    entries = [
        RankEntry(c.sequence, objective_value(c, objective, library), float(c.metrics["duration"]))
        for c in candidates
    ]
    return sorted(entries, key=rank_key)


def rank_key(e: RankEntry) -> tuple[float, float, str]:
    """The ranking's order: objective value, then duration, then the assembly string."""
    return (e.value, e.duration, e.assembly)
