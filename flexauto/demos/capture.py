"""Motion-capture recordings into demonstrations: C3D marker files and OptiTrack Motive CSV.

``layout.toml`` defines each rigid body by its markers' positions in the body's own frame, in
metres, as capture software does::

    [tool.markers]            # the hand-held tool; its frame is the tcp
    T1 = [0.0, 0.0, 0.12]
    T2 = [0.05, 0.0, 0.10]
    T3 = [0.0, 0.04, 0.10]
    [frames.box.markers]      # a task object: its pose at the first valid sample is the frame
    B1 = [0.0, 0.0, 0.0]
    ...
    [limits]                  # optional
    max_gap = 0.1             # longest occlusion that is interpolated [s]
    max_residual = 0.002      # largest RMS marker residual of a rigid fit [m]

C3D (read with the maintained ``c3d`` package): markers by label, ``POINT:UNITS`` honoured
(mm, cm, m), a sample with a negative residual is an occlusion. Poses are least-squares rigid
fits of the layout's markers (scipy's ``Rotation.align_vectors`` on centred points). Occlusions
up to ``max_gap`` are interpolated linearly per marker; longer ones, a layout marker the file
lacks, or a fit residual above ``max_residual`` are a :class:`DemoError` naming the file, the
marker and the time. *Swapped labels* (two markers of one body exchanged by the capture
software's labeller, the common failure) are repaired where exchanging two labels brings the
residual under the limit; the repair is reported (file, markers, time span).

Motive CSV rigid-body exports: the header names each rigid body and its columns (rotation
quaternion X, Y, Z, W and position X, Y, Z), ``Length Units`` gives the unit; the layout's tool
and frame names are the rigid-body names (``tool`` and each ``[frames.<name>]``; their markers
are not used): Motive has already fitted the bodies, so set the tool body's pivot at the tcp.
Empty cells are occlusions and follow the same gap rule (position linear, rotation slerp).
"""

from __future__ import annotations

import csv
import struct
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from flexauto.demos.layout import Layout
from flexauto.demos.markers import UNITS, Recording, fill_gaps, fit_rigid, track_body
from flexauto.errors import DemoError
from flexauto.files import QUAT_TOL, increasing_time, read_text
from flexauto.geometry import SE3

__all__ = ["Layout", "Recording", "fit_rigid", "import_recording", "read_c3d", "read_motive_csv"]


def read_c3d(path: str | Path) -> Recording:
    """Read a C3D file's labelled markers (``POINT:UNITS`` honoured, occlusions as NaN)."""
    import c3d

    path = Path(path)
    try:
        with path.open("rb") as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "No analog data found in file."
            warnings.simplefilter("ignore", RuntimeWarning)  # its casts of corrupt samples
            reader = c3d.Reader(fh)
            labels = [str(s).strip() for s in reader.point_labels]
            units = (reader.get_string("POINT:UNITS") or "mm").strip().lower()
            rate = float(reader.point_rate)
            first, last = int(reader.first_frame), int(reader.last_frame)
            frames = [(i, p[:, :3].copy(), p[:, 3].copy()) for i, p, _ in reader.read_frames()]
    # the c3d package's own failures on a short or corrupt file: a header or parameter block
    # cut short (struct.error), a parameter group it lacks (AttributeError on None)
    except (OSError, ValueError, KeyError, AssertionError, EOFError, struct.error,
            AttributeError, IndexError, TypeError) as exc:  # fmt: skip
        raise DemoError(f"{path}: not a readable C3D file ({exc})") from None
    if frames and len(frames) != last - first + 1:
        raise DemoError(
            f"{path}: truncated: {len(frames)} frames of the {last - first + 1} its header "
            f"declares (frames {first}..{last})"
        )
    if units not in UNITS:
        raise DemoError(f"{path}: POINT:UNITS {units!r}; accepted {sorted(UNITS)}")
    if not frames:
        raise DemoError(f"{path}: no frames")
    idx = np.array([f[0] for f in frames], dtype=float)
    xyz = np.stack([f[1] for f in frames]) * UNITS[units]  # (T, M, 3)
    res = np.stack([f[2] for f in frames])  # (T, M)
    xyz[res < 0] = np.nan
    t = (idx - first) / rate
    return Recording(path, t, {lab: xyz[:, i] for i, lab in enumerate(labels)})


def _columns(t: np.ndarray, tool: list[SE3]) -> dict[str, np.ndarray]:
    pos = np.array([p.translation for p in tool])
    q = np.array([p.quaternion for p in tool])
    for i in range(1, len(q)):
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    cols = {"t": t, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]}
    cols.update({"qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3]})
    return cols


def read_motive_csv(path: str | Path, layout: Layout) -> tuple[np.ndarray, dict[str, list[SE3]]]:
    """Rigid-body poses of a Motive CSV export for the layout's bodies (``tool`` + frames).

    Returns:
        Times [s] ``(T,)`` and the poses per body name (``"tool"`` and each frame).
    """
    path = Path(path)
    rows = list(csv.reader(read_text(path, DemoError).splitlines()))
    if not rows or not rows[0] or rows[0][0].strip() != "Format Version":
        raise DemoError(f"{path}: not a Motive CSV export (first cell 'Format Version')")
    meta = dict(zip(rows[0][::2], rows[0][1::2], strict=False))
    unit = meta.get("Length Units", "Meters").strip().lower()
    if unit not in UNITS:
        raise DemoError(f"{path}: Length Units {unit!r}; accepted Meters, Centimeters, Millimeters")
    scale = UNITS[unit]
    kind_row = next(
        (i for i, r in enumerate(rows[:8]) if len(r) > 1 and r[1].strip() == "Type"), -1
    )
    if kind_row < 0 or len(rows) < kind_row + 6 or rows[kind_row + 1][1:2] != ["Name"]:
        raise DemoError(f"{path}: header rows 'Type' and 'Name' missing (a Motive CSV export)")
    kinds, names = rows[kind_row], rows[kind_row + 1]
    group_row, axis_row = rows[kind_row + 3], rows[kind_row + 4]
    data = [r for r in rows[kind_row + 5 :] if len(r) > 1 and r[1].strip()]
    bodies = ["tool", *layout.frames]
    try:
        t = np.array([float(r[1]) for r in data])
    except ValueError as exc:
        raise DemoError(f"{path}: a time cell is not a number ({exc})") from None
    t = increasing_time(t, f"{path}: Time (Seconds)", DemoError)  # (a Slerp needs it)
    out = {}
    for body in bodies:
        cols = {}
        for c, (k, n) in enumerate(zip(kinds, names, strict=False)):
            if k.strip() == "Rigid Body" and n.strip() == body:
                if c >= min(len(group_row), len(axis_row)):  # a header row cut short
                    raise DemoError(
                        f"{path}: header column {c + 1} of rigid body {body!r} has no "
                        "group / axis cell (rows 'Rotation'/'Position' and 'X'...)"
                    )
                cols[(group_row[c].strip(), axis_row[c].strip())] = c
        need = [("Rotation", a) for a in "XYZW"] + [("Position", a) for a in "XYZ"]
        if any(key not in cols for key in need):
            found = sorted({n.strip() for k, n in zip(kinds, names, strict=False)
                            if k.strip() == "Rigid Body"})  # fmt: skip
            raise DemoError(f"{path}: rigid body {body!r} of the layout not exported (rigid "
                            f"bodies: {found})")  # fmt: skip
        vals = np.full((len(t), 7), np.nan)
        for r_i, r in enumerate(data):
            for j, key in enumerate(need):
                cell = r[cols[key]].strip() if cols[key] < len(r) else ""
                if cell:
                    where = f"{path}: row {kind_row + 6 + r_i}: {body} {key[0]} {key[1]}"
                    try:
                        vals[r_i, j] = float(cell)
                    except ValueError:
                        raise DemoError(f"{where} = {cell!r} is not a number") from None
                    if np.isinf(vals[r_i, j]):
                        raise DemoError(f"{where} = {cell!r}: expected a finite number")
        norms = np.linalg.norm(vals[:, :4], axis=1)  # NaN where occluded
        off = np.flatnonzero(np.abs(norms - 1.0) > QUAT_TOL)
        if off.size:
            r_i = int(off[0])
            raise DemoError(
                f"{path}: row {kind_row + 6 + r_i}: {body} Rotation {vals[r_i, :4].tolist()} "
                f"has norm {norms[r_i]:.6g}; expected a unit quaternion (norm 1 +- {QUAT_TOL})"
            )
        out[body] = _fill_poses(path, body, t, vals, scale, layout.max_gap)
    return t, out


def _fill_poses(path: Path, body: str, t: np.ndarray, vals: np.ndarray, scale: float,
                max_gap: float) -> list[SE3]:  # fmt: skip
    bad = np.isnan(vals).any(axis=1)
    rec = Recording(path, t, {body: np.where(bad[:, None], np.nan, vals[:, 4:7] * scale)})
    pos = fill_gaps(rec, [body], max_gap)[body]
    good = np.flatnonzero(~bad)
    if good.size < 2:
        raise DemoError(
            f"{path}: rigid body {body!r} is tracked in {good.size} of {t.size} samples; "
            "at least 2 are needed"
        )
    rots = Rotation.from_quat(vals[good, :4])  # Motive: X, Y, Z, W
    rot = Slerp(t[good], rots)(np.clip(t, t[good[0]], t[good[-1]]))
    return [SE3(R, p) for R, p in zip(rot.as_matrix(), pos, strict=True)]


def import_recording(path: str | Path, layout: Layout) -> tuple[dict, dict[str, SE3], list[str]]:
    """Read one recording (``.c3d`` or Motive ``.csv``) into demonstration columns and frames.

    Returns:
        The CSV columns (``t, x, y, z, qw, qx, qy, qz``), the task frames (their poses at the
        first sample) and the repairs made (sentences).
    """
    path = Path(path)
    repairs: list[str] = []
    if path.suffix.lower() == ".c3d":
        rec = read_c3d(path)
        t = rec.t
        tool = track_body(rec, "tool", layout.tool, layout, repairs)
        frames = {}
        for name, model in layout.frames.items():
            missing = [m for m in model if m not in rec.markers]
            if missing:
                raise DemoError(f"{path}: marker {missing[0]!r} of frame {name} is not in the "
                                f"file (markers: {sorted(rec.markers)})")  # fmt: skip
            seen = np.all([~np.isnan(rec.markers[m]).any(axis=1) for m in model], axis=0)
            if not seen.any():
                raise DemoError(f"{path}: frame {name}: its markers are never all visible")
            k = int(np.argmax(seen))  # the first valid sample
            sub = Recording(rec.path, rec.t[k : k + 1], {m: rec.markers[m][k : k + 1]
                                                          for m in model})  # fmt: skip
            frames[name] = track_body(sub, f"frame {name}", model, layout, repairs)[0]
    elif path.suffix.lower() == ".csv":
        t, bodies = read_motive_csv(path, layout)
        tool = bodies["tool"]
        frames = {n: bodies[n][0] for n in layout.frames}
    else:
        raise DemoError(f"{path}: unknown recording type {path.suffix!r}; accepted .c3d, .csv")
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise DemoError(f"{path}: sample times are not increasing")
    return _columns(t - t[0], tool), frames, repairs
