"""Reading and writing demonstration files (the folder format of DESIGN.md).

``<name>.csv``: header ``t,x,y,z,qw,qx,qy,qz`` plus optional extra columns (e.g. ``grip``), SI
units, unit quaternions w first. ``<name>.frames.json``:
``{"frames": {"<frame>": {"position": [x, y, z], "quaternion": [w, x, y, z]}}}``.
Every problem raises :class:`~flexauto.errors.DemoError` naming the file and the row.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from flexauto.errors import DemoError
from flexauto.geometry import SE3

__all__ = [
    "MIN_SAMPLES",
    "QUAT_TOL",
    "REQUIRED_COLUMNS",
    "frames_to_json",
    "read_csv",
    "read_frames_json",
    "write_csv",
    "write_frames_json",
]

REQUIRED_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
MIN_SAMPLES = 20
QUAT_TOL = 1e-3  # largest accepted deviation of a quaternion norm from 1


def read_csv(path: str | Path) -> tuple[list[str], np.ndarray]:
    """Read and validate one demonstration CSV.

    Returns:
        The column names and the data ``(N, C)``, quaternions renormalised.

    Raises:
        DemoError: missing/duplicate columns, a non-numeric, NaN or infinite cell, time not
            strictly increasing, fewer than ``MIN_SAMPLES`` rows, or a quaternion norm off by
            more than ``QUAT_TOL``; the message names the file, row (1-based file line) and
            column.
    """
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise DemoError(f"{path}: cannot read ({exc.strerror})") from exc
    if not rows:
        raise DemoError(f"{path}: empty file, expected a header {','.join(REQUIRED_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise DemoError(f"{path}: missing required column(s) {missing}; header is {header}")
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup or "" in header:
        raise DemoError(f"{path}: duplicate or empty column name(s) {dup or ['']} in header")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:]):
        line = i + 2
        if len(row) != len(header):
            raise DemoError(
                f"{path}: row {line} has {len(row)} values, the header has {len(header)}"
            )
        for c, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise DemoError(
                    f"{path}: row {line}, column '{header[c]}': not a number: {cell!r}"
                ) from None
            if not math.isfinite(v):
                raise DemoError(f"{path}: row {line}, column '{header[c]}': value {cell} (NaN/inf)")
            data[i, c] = v
    if data.shape[0] < MIN_SAMPLES:
        raise DemoError(f"{path}: {data.shape[0]} samples, at least {MIN_SAMPLES} are needed")
    t = data[:, header.index("t")]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        r = int(bad[0])
        raise DemoError(
            f"{path}: row {r + 3}: time {float(t[r + 1])!r} does not increase "
            f"(previous {float(t[r])!r})"
        )
    qi = [header.index(c) for c in ("qw", "qx", "qy", "qz")]
    norm = np.linalg.norm(data[:, qi], axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_TOL)
    if bad.size:
        r = int(bad[0])
        raise DemoError(
            f"{path}: row {r + 2}: quaternion norm {norm[r]:.6g} is off by more than {QUAT_TOL}"
        )
    data[:, qi] /= norm[:, None]
    return header, data


def _vector(path: Path, frame: str, key: str, value: object, n: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        v = np.empty(0)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise DemoError(
            f"{path}: frame '{frame}': '{key}' must be {n} finite numbers, got {value!r}"
        )
    return v


def read_frames_json(path: str | Path) -> dict[str, SE3]:
    """Read a ``frames.json`` file into frame poses (world), in file order.

    Raises:
        DemoError: unreadable JSON, no ``frames`` object, no frame, or a bad position or
            quaternion (norm off by more than ``QUAT_TOL``); the message names file and frame.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise DemoError(f"{path}: cannot read ({exc.strerror})") from exc
    except json.JSONDecodeError as exc:
        raise DemoError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from exc
    frames = doc.get("frames") if isinstance(doc, dict) else None
    if not isinstance(frames, dict) or not frames:
        raise DemoError(f'{path}: expected {{"frames": {{"<name>": {{...}}}}}} with a frame')
    out: dict[str, SE3] = {}
    for name, spec in frames.items():
        if not isinstance(spec, dict):
            raise DemoError(f"{path}: frame '{name}' must be an object with position, quaternion")
        p = _vector(path, name, "position", spec.get("position"), 3)
        q = _vector(path, name, "quaternion", spec.get("quaternion"), 4)
        if abs(np.linalg.norm(q) - 1.0) > QUAT_TOL:
            raise DemoError(
                f"{path}: frame '{name}': quaternion norm {np.linalg.norm(q):.6g} is off by "
                f"more than {QUAT_TOL}"
            )
        out[str(name)] = SE3.from_pos_quat(p, q)
    return out


def _atomic_write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w", newline="") as fh:
        fh.write(text)
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def write_csv(path: str | Path, columns: Mapping[str, np.ndarray]) -> None:
    """Write a demonstration CSV atomically; ``columns`` maps names to ``(N,)`` arrays."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    lines = [",".join(names)]
    lines += [",".join(f"{v:.9g}" for v in row) for row in data]
    _atomic_write(Path(path), "\n".join(lines) + "\n")


def frames_to_json(frames: Mapping[str, SE3]) -> str:
    """The ``frames.json`` text of frame poses."""
    doc = {
        "frames": {
            n: {
                "position": [round(float(v), 9) for v in f.translation],
                "quaternion": [round(float(v), 12) for v in f.quaternion],
            }
            for n, f in frames.items()
        }
    }
    return json.dumps(doc, indent=2) + "\n"


def write_frames_json(path: str | Path, frames: Mapping[str, SE3]) -> None:
    """Write a ``frames.json`` file atomically."""
    _atomic_write(Path(path), frames_to_json(frames))
