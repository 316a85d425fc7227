"""Reading and writing demonstration files (the folder format of DESIGN.md).

``<name>.csv``: header ``t,x,y,z,qw,qx,qy,qz`` plus optional extra columns (e.g. ``grip``), SI
units, unit quaternions w first. ``<name>.frames.json``:
``{"frames": {"<frame>": {"position": [x, y, z], "quaternion": [w, x, y, z]}}}``.
Every problem raises :class:`~flexauto.errors.DemoError` naming the file and the row.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from flexauto.errors import DemoError, FlexautoError
from flexauto.files import QUAT_TOL, check_keys, float_array, read_json, read_text, unit_quaternions
from flexauto.geometry import SE3

__all__ = [
    "MAX_ABS",
    "MIN_SAMPLES",
    "QUAT_TOL",
    "REQUIRED_COLUMNS",
    "frames_from_doc",
    "frames_to_json",
    "read_csv",
    "read_frames_json",
    "write_csv",
    "write_frames_json",
]

REQUIRED_COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
MIN_SAMPLES = 20
MAX_ABS = 1e6  # largest accepted magnitude of a cell (time [s], position [m], extras)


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
        rows = list(csv.reader(io.StringIO(read_text(path, DemoError), newline="")))
    except csv.Error as exc:
        raise DemoError(f"{path}: not a CSV file ({exc})") from None
    header = _header(rows, path)
    data = _numbers(rows[1:], header, path)
    _check_time(data[:, header.index("t")], path)
    qi = [header.index(c) for c in ("qw", "qx", "qy", "qz")]
    data[:, qi] /= _quaternion_norms(data[:, qi], path)[:, None]
    return header, data


def _header(rows: list[list[str]], path: Path) -> list[str]:
    """The stripped column names of the CSV's first row.

    Raises:
        DemoError: No rows, a required column missing, a duplicate or empty name.
    """
    if not rows:
        raise DemoError(f"{path}: empty file, expected a header {','.join(REQUIRED_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise DemoError(f"{path}: missing required column(s) {missing}; header is {header}")
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup or "" in header:
        raise DemoError(f"{path}: duplicate or empty column name(s) {dup or ['']} in header")
    return header


def _numbers(rows: list[list[str]], header: list[str], path: Path) -> np.ndarray:
    """The data rows (after the header) as numbers.  # (N, C)

    Raises:
        DemoError: A row with another number of values than the header, a non-numeric cell,
            or one that is not finite or larger than ``MAX_ABS`` (naming row and column).
    """
    data = np.empty((len(rows), len(header)))
    for i, row in enumerate(rows):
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
            if not math.isfinite(v) or abs(v) > MAX_ABS:
                raise DemoError(
                    f"{path}: row {line}, column '{header[c]}': value {cell.strip()} is out of "
                    f"range; accepted finite numbers with |value| <= {MAX_ABS:g}"
                )
            data[i, c] = v
    if data.shape[0] < MIN_SAMPLES:
        raise DemoError(f"{path}: {data.shape[0]} samples, at least {MIN_SAMPLES} are needed")
    return data


def _check_time(t: np.ndarray, path: Path) -> None:
    """Check that time [s] (N,) strictly increases.

    Raises:
        DemoError: It does not (naming the file line).
    """
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        r = int(bad[0])
        raise DemoError(
            f"{path}: row {r + 3}: time {float(t[r + 1])!r} does not increase "
            f"(previous {float(t[r])!r})"
        )


def _quaternion_norms(q: np.ndarray, path: Path) -> np.ndarray:
    """The norms (N,) of the quaternions (N, 4), each within ``QUAT_TOL`` of 1.

    Raises:
        DemoError: A norm is off by more (naming the file line).
    """
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norm - 1.0) > QUAT_TOL)
    if bad.size:
        r = int(bad[0])
        raise DemoError(
            f"{path}: row {r + 2}: quaternion norm {norm[r]:.6g} is off by more than {QUAT_TOL}"
        )
    return norm


def frames_from_doc(
    doc: object, source: str, error: type[FlexautoError] = DemoError
) -> dict[str, SE3]:
    """Frame poses from a parsed ``frames.json`` document, in file order.

    Args:
        doc: The parsed JSON.
        source: Where it came from (a file, or ``traj.npz: frames_json``), for messages.
        error: Error class to raise.

    Raises:
        error: No ``frames`` object, an unknown key, no frame, or a bad position or quaternion
            (not 3/4 finite numbers within 1e6 m, or a norm off by more than ``QUAT_TOL``);
            the message names the source and the frame.
    """
    frames = doc.get("frames") if isinstance(doc, dict) else None
    if not isinstance(frames, dict) or not frames:
        raise error(f'{source}: expected {{"frames": {{"<name>": {{...}}}}}} with a frame')
    check_keys(doc, ("frames",), source, error)  # type: ignore[arg-type]
    out: dict[str, SE3] = {}
    for name, spec in frames.items():
        where = f"{source}: frame '{name}'"
        if not isinstance(spec, dict):
            raise error(f"{where} must be an object with position, quaternion")
        check_keys(spec, ("position", "quaternion"), where, error)
        for key in ("position", "quaternion"):
            if key not in spec:
                raise error(f"{where}: missing '{key}'")
        p = float_array(spec["position"], f"{where}: 'position'", error, shape=(3,), max_abs=1e6)
        q = float_array(
            spec["quaternion"], f"{where}: 'quaternion'", error, shape=(4,), max_abs=1e6
        )
        q = unit_quaternions(q, f"{where}: 'quaternion'", error, tol=QUAT_TOL)
        out[str(name)] = SE3.from_pos_quat(p, q)
    return out


def read_frames_json(path: str | Path) -> dict[str, SE3]:
    """Read a ``frames.json`` file into frame poses (world), in file order.

    Raises:
        DemoError: Unreadable, not UTF-8, invalid or too deeply nested JSON, no ``frames``
            object, no frame, or a bad position or quaternion; naming the file and frame.
    """
    return frames_from_doc(read_json(path, DemoError, max_bytes=2**20), str(path))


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
