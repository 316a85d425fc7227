"""The partial results of a synthesis run (``DIR/partial.jsonl``), so an interrupted run resumes.

One JSON line per candidate the expensive stages finished, appended and flushed as results
come back: ``{"sequence", "stage", "reason"}`` for an elimination, ``{"sequence",
"feasible": true, "metrics"}`` for a feasible candidate. The first line names the run (task,
module set, end-effector, objective, and a digest of what they hold: the trajectory, the task
settings, the scene file, the module counts, rules and module files), so ``--resume`` refuses a
journal of another run, also one of the same task name reproduced for other frames. A line cut
short by the interruption is ignored. On resume, the candidates in the journal are not
evaluated again; feasible ones whose arrays are needed (the best, the closed-loop runs) are
evaluated again (every stage is deterministic, so the result is the same).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from flexauto.errors import SynthesisError
from flexauto.synthesis.candidate import Candidate, Elimination

if TYPE_CHECKING:
    from flexauto.modules.sets import ModuleSet
    from flexauto.synthesis.task import SynthesisTask

__all__ = ["Journal", "inputs_digest", "read_journal"]

Record = Candidate | Elimination


def _file_bytes(path: Path | None) -> bytes:
    return path.read_bytes() if path is not None and path.is_file() else b""


def inputs_digest(module_set: ModuleSet, tasks: Iterable[SynthesisTask]) -> str:
    """SHA-256 of what decides the outcomes: each task's arrays, settings and scene file, and
    the set's counts, rules, end-effector and module files (fragments with their sidecars, or
    the database). Names alone do not: ``door`` reproduced for new frames is another task."""
    h = hashlib.sha256()
    for task in tasks:
        for arr in (task.t, task.position, task.quaternion, task.grip, task.wrench,
                    task.wrench_active, task.sample_indices, task.waypoint_indices,
                    task.base_pose.as_matrix()):  # fmt: skip
            a = np.ascontiguousarray(np.zeros(0) if arr is None else arr)
            h.update(repr((a.dtype.str, a.shape)).encode() + a.tobytes())
        h.update(repr((task.required_dof, task.free_tool_axis, task.collision_bodies,
                       sorted((task.frames or {}).items()))).encode())  # fmt: skip
        h.update(_file_bytes(task.scene_xml))
    rules = {k: sorted(map(repr, v)) for k, v in vars(module_set.rules).items()}  # (sets:
    h.update(repr((sorted(module_set.counts.items()), sorted(rules.items()),  # no hash order)
                   module_set.end_effector)).encode())  # fmt: skip
    library = module_set.library
    sources = sorted({library[name].source for name in module_set.counts if name in library})
    for src in sources:
        h.update(str(src).encode() + _file_bytes(src) + _file_bytes(src.with_suffix(".toml")))
    return h.hexdigest()


def _header(run: dict[str, Any]) -> dict[str, Any]:
    return {"journal": 1, **run}


def _differs(head: Any, now: dict[str, Any]) -> str:
    """Which of the run's keys the journal's first line has otherwise."""
    if not isinstance(head, dict):
        return f"its first line is {str(head)[:60]!r}"
    keys = [k for k in now if head.get(k) != now[k]] or [k for k in head if k not in now]
    if "inputs" not in head:
        return "it was written before journals held a digest of their inputs"
    what = {"inputs": "the trajectory, task settings, scene or module data"}
    return "; ".join(
        f"{k}: {what[k]} differ" if k in what else f"{k} {head.get(k)!r}, this run {now.get(k)!r}"
        for k in keys
    )


def read_journal(path: Path, run: dict[str, Any]) -> dict[str, Record]:
    """The outcomes recorded in ``path`` by sequence (empty when there is no file).

    Raises:
        SynthesisError: The journal belongs to another run (task, set, tool or objective).
    """
    if not path.is_file():
        return {}
    out: dict[str, Record] = {}
    lines = path.read_text().splitlines()
    if not lines:
        return out
    try:
        head = json.loads(lines[0])
    except json.JSONDecodeError:
        head = None
    if head != _header(run):
        raise SynthesisError(
            f"{path}: partial results of another run ({_differs(head, _header(run))}). "
            "Use another --out or drop --resume"
        )
    for line in lines[1:]:
        try:
            rec = json.loads(line)
            seq = str(rec["sequence"])
        except (json.JSONDecodeError, KeyError, TypeError):
            continue  # the line the interruption cut short
        names = tuple(seq.split(","))
        if rec.get("feasible"):
            out[seq] = Candidate(names, metrics=dict(rec.get("metrics", {})))
        else:
            out[seq] = Elimination(seq, str(rec["stage"]), str(rec["reason"]))
    return out


class Journal:
    """Appends outcomes to ``path`` as they come back.

    Args:
        path: The journal file.
        run: What names the run (written as the first line of a new journal).
        append: Keep the existing lines (resume) instead of starting a new journal.
    """

    def __init__(self, path: Path, run: dict[str, Any], append: bool) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fresh = not append or not path.is_file() or path.stat().st_size == 0
        self.path = path
        self._fh: IO[str] = path.open("w" if fresh else "a")
        if fresh:
            self._fh.write(json.dumps(_header(run)) + "\n")
            self._fh.flush()

    def record(self, res: Record) -> None:
        """Append one outcome."""
        if isinstance(res, Elimination):
            rec: dict[str, Any] = {"sequence": res.sequence, "stage": res.stage}
            rec["reason"] = res.reason
        else:
            metrics = {k: v for k, v in res.metrics.items() if isinstance(v, int | float | str)}
            rec = {"sequence": res.sequence, "feasible": True, "metrics": metrics}
        self._fh.write(json.dumps(rec) + "\n")
        self._fh.flush()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    def __repr__(self) -> str:
        return f"Journal({str(self.path)!r})"
