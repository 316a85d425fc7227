"""The partial results of a synthesis run (``DIR/partial.jsonl``), so an interrupted run resumes.

One JSON line per candidate the expensive stages finished, appended and flushed as results
come back: ``{"sequence", "stage", "reason"}`` for an elimination, ``{"sequence",
"feasible": true, "metrics"}`` for a feasible candidate. The first line names the run (task,
module set, end-effector, objective); ``--resume`` refuses a journal of another run. A line cut
short by the interruption is ignored. On resume, the candidates in the journal are not
evaluated again; feasible ones whose arrays are needed (the best, the closed-loop runs) are
evaluated again (every stage is deterministic, so the result is the same).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO, Any

from flexauto.errors import SynthesisError
from flexauto.synthesis.candidate import Candidate, Elimination

__all__ = ["Journal", "read_journal"]

Record = Candidate | Elimination


def _header(run: dict[str, Any]) -> dict[str, Any]:
    return {"journal": 1, **run}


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
            f"{path}: partial results of another run ({head!r}); this run is {_header(run)!r}. "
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
