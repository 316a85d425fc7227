"""A validated, preprocessed set of demonstrations from one folder."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexauto.demos.io import REQUIRED_COLUMNS, read_csv, read_frames_json
from flexauto.demos.preprocess import align_sign, motion_bounds, resample, sign_continuous
from flexauto.errors import DemoError
from flexauto.geometry import SE3

__all__ = ["DemoSet", "Demonstration", "parse_trim"]


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One demonstration after trimming and time rescaling.

    Attributes:
        name: File stem.
        s: Normalised time in [0, 1].  # (M,)
        position: Tool (tcp) positions, world [m].  # (M, 3)
        quaternion: Tool orientations ``(w, x, y, z)``, sign-continuous.  # (M, 4)
        extras: Extra columns by name, e.g. ``grip``.  # each (M,)
        frames: Task frame poses (world) during this demonstration.
        bounds: Kept interval of the recording ``(t0, t1)`` [s].
        auto_trimmed: Whether ``bounds`` came from the motion threshold.
    """

    name: str
    s: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    extras: dict[str, np.ndarray]
    frames: dict[str, SE3]
    bounds: tuple[float, float]
    auto_trimmed: bool = True

    @property
    def duration(self) -> float:
        """Length of the kept interval [s]."""
        return self.bounds[1] - self.bounds[0]

    def __repr__(self) -> str:
        return (
            f"Demonstration({self.name!r}, samples={self.s.size}, "
            f"kept={self.bounds[0]:.3f}:{self.bounds[1]:.3f} s, extras={list(self.extras)}, "
            f"frames={list(self.frames)})"
        )


def parse_trim(items: list[str] | None) -> dict[str, tuple[float, float]]:
    """Parse ``name=t0:t1`` strings (the ``--trim`` option) into bounds [s]."""
    out: dict[str, tuple[float, float]] = {}
    for item in items or []:
        name, sep, rng = item.partition("=")
        a, sep2, b = rng.partition(":")
        try:
            if not (sep and sep2 and name):
                raise ValueError
            out[name] = (float(a), float(b))
        except ValueError:
            raise DemoError(f"--trim {item!r}: expected NAME=T0:T1 with times in seconds") from None
    return out


@dataclass(frozen=True, eq=False)
class DemoSet:
    """Demonstrations sharing frame names and extra columns.

    Attributes:
        demos: The demonstrations, sorted by name.
        frame_names: Task frame names, in the order of the first file.
        extra_names: Extra column names, in file order.
        folder: Where they were read from.
    """

    demos: tuple[Demonstration, ...]
    frame_names: tuple[str, ...]
    extra_names: tuple[str, ...]
    folder: Path | None = field(default=None)

    @classmethod
    def from_folder(
        cls,
        path: str | Path,
        trim: Mapping[str, tuple[float, float]] | None = None,
        samples: int = 200,
        rel_threshold: float = 0.05,
    ) -> DemoSet:
        """Load, validate and preprocess every ``<name>.csv`` + ``<name>.frames.json``.

        Args:
            path: The folder.
            trim: Explicit kept interval [s] per demonstration name, instead of the
                automatic motion threshold.
            samples: Points per demonstration after resampling.
            rel_threshold: Motion threshold as a fraction of the peak speed.

        Raises:
            DemoError: not a folder, no demonstration, a CSV without frames file or a frames
                file without CSV, differing
                frame names or extra columns, an unknown name in ``trim``, bad file content.
        """
        folder = Path(path)
        csvs, trim = _demo_csvs(folder, trim, samples, rel_threshold)
        demos: list[Demonstration] = []
        frame_names: tuple[str, ...] = ()
        extra_names: tuple[str, ...] = ()
        ref_q: np.ndarray | None = None
        for csv_path in csvs:
            fj = csv_path.with_name(csv_path.stem + ".frames.json")
            if not fj.is_file():
                raise DemoError(f"{csv_path}: no frames file {fj.name} next to it")
            header, data = read_csv(csv_path)
            frames = read_frames_json(fj)
            extras = tuple(c for c in header if c not in REQUIRED_COLUMNS)
            if not demos:
                frame_names, extra_names = tuple(frames), extras
            else:
                _check_same_names(csv_path, fj, frames, extras, frame_names, extra_names, demos[0])
            col = {c: data[:, header.index(c)] for c in header}
            q = sign_continuous(np.column_stack([col[c] for c in ("qw", "qx", "qy", "qz")]))
            if ref_q is None:
                ref_q = q[0] if q[0][np.flatnonzero(q[0])[0]] > 0 else -q[0]
            q = align_sign(q, ref_q)
            names = (frame_names, extra_names)
            bounds = trim.get(csv_path.stem)
            demo = _preprocess(csv_path, col, q, frames, *names, bounds, samples, rel_threshold)
            demos.append(demo)
        return cls(tuple(demos), frame_names, extra_names, folder)

    @property
    def mean_duration(self) -> float:
        """Mean kept duration of the demonstrations [s]."""
        return float(np.mean([d.duration for d in self.demos]))

    def __len__(self) -> int:
        return len(self.demos)

    def __repr__(self) -> str:
        return (
            f"DemoSet({len(self.demos)} demonstrations from {self.folder}, frames="
            f"{list(self.frame_names)}, extras={list(self.extra_names)}, "
            f"mean duration {self.mean_duration:.2f} s)"
        )


def _demo_csvs(
    folder: Path,
    trim: Mapping[str, tuple[float, float]] | None,
    samples: int,
    rel_threshold: float,
) -> tuple[list[Path], dict[str, tuple[float, float]]]:
    """The demonstration CSVs of ``folder`` (sorted) and ``trim`` as a dict, checked.

    Raises:
        DemoError: ``samples`` < 10, ``rel_threshold`` not in (0, 1), not a folder, no CSV,
            a frames file without CSV, an unknown name in ``trim``.
    """
    if samples < 10:
        raise DemoError(f"samples={samples}: resample to at least 10 points per demonstration")
    if not 0.0 < rel_threshold < 1.0:
        raise DemoError(f"motion threshold {rel_threshold}: must be between 0 and 1 (of peak)")
    if not folder.is_dir():
        raise DemoError(f"{folder}: not a folder of demonstrations")
    csvs = sorted(folder.glob("*.csv"))
    if not csvs:
        raise DemoError(f"{folder}: empty, no <name>.csv + <name>.frames.json demonstration")
    stems = {p.stem for p in csvs}
    orphans = sorted(
        p.name for p in folder.glob("*.frames.json") if p.name[: -len(".frames.json")] not in stems
    )
    if orphans:
        raise DemoError(f"{folder}: frames file(s) {orphans} without a matching <name>.csv")
    trim = dict(trim or {})
    unknown = sorted(set(trim) - {p.stem for p in csvs})
    if unknown:
        raise DemoError(
            f"--trim names unknown demonstration(s) {unknown}; known: {[p.stem for p in csvs]}"
        )
    return csvs, trim


def _check_same_names(
    csv_path: Path,
    fj: Path,
    frames: Mapping[str, SE3],
    extras: tuple[str, ...],
    frame_names: tuple[str, ...],
    extra_names: tuple[str, ...],
    first: Demonstration,
) -> None:
    """Check that a demonstration has the frame names and extra columns of the first one.

    Raises:
        DemoError: They differ (naming both files).
    """
    if set(frames) != set(frame_names):
        raise DemoError(
            f"{fj}: frame names {sorted(frames)} differ from {sorted(frame_names)} "
            f"in {first.name}.frames.json"
        )
    if set(extras) != set(extra_names):
        raise DemoError(
            f"{csv_path}: extra columns {list(extras)} differ from {list(extra_names)} "
            f"in {first.name}.csv"
        )


MIN_MOTION = (5e-3, np.deg2rad(2.0))  # the kept part moves the tool at least [m], [rad]
MAX_FRAME_DISTANCE = 10.0  # the tool stays this near some task frame [m] (units check)


def _check_moves_near_frames(
    csv_path: Path,
    pos: np.ndarray,
    q: np.ndarray,
    frames: Mapping[str, SE3],
    bounds: tuple[float, float],
) -> None:
    """The kept part of a demonstration (``bounds`` [s]; positions ``pos`` (M, 3) [m],
    quaternions ``q`` (M, 4)) moves the tool (``MIN_MOTION``) and, with task frames, stays
    within ``MAX_FRAME_DISTANCE`` of one of them for most of it (positions in metres).

    Raises:
        DemoError: The tool never moves, or its median distance to the nearest frame origin is
            above ``MAX_FRAME_DISTANCE`` (positions in millimetres, or frames of another
            situation), naming the file and the figures.
    """
    moved = float(np.max(np.linalg.norm(pos - pos[0], axis=1)))
    turned = float(np.max(2.0 * np.arccos(np.clip(np.abs(q @ q[0]), 0.0, 1.0))))
    if moved < MIN_MOTION[0] and turned < MIN_MOTION[1]:
        raise DemoError(
            f"{csv_path}: the tool never moves in {bounds[0]:g}..{bounds[1]:g} s "
            f"({moved * 1e3:.3g} mm, {np.rad2deg(turned):.3g} deg from its first pose); a "
            f"demonstration must move it at least {MIN_MOTION[0] * 1e3:g} mm or "
            f"{np.rad2deg(MIN_MOTION[1]):g} deg"
        )
    if not frames:
        return
    origins = np.array([f.translation for f in frames.values()])  # (F, 3)
    near = np.min(np.linalg.norm(pos[:, None, :] - origins[None], axis=2), axis=1)  # (T,)
    median = float(np.median(near))
    if median > MAX_FRAME_DISTANCE:
        raise DemoError(
            f"{csv_path}: the tool is {median:.4g} m (median) from the nearest task frame "
            f"origin of {csv_path.name[: -len('.csv')]}.frames.json; positions and frames are "
            f"in metres and must lie within {MAX_FRAME_DISTANCE:g} m (millimetres?)"
        )


def _preprocess(
    csv_path: Path,
    col: dict[str, np.ndarray],
    q: np.ndarray,
    frames: Mapping[str, SE3],
    frame_names: tuple[str, ...],
    extra_names: tuple[str, ...],
    bounds: tuple[float, float] | None,
    samples: int,
    rel_threshold: float,
) -> Demonstration:
    """Trim (``bounds`` [s], or the motion threshold when None) and resample one recording.

    Args:
        csv_path: The CSV (its stem names the demonstration).
        col: The CSV columns by name.  # each (T,)
        q: Sign-aligned tcp quaternions ``(w, x, y, z)``.  # (T, 4)
        frames: Task frame poses (world) of this demonstration.
        frame_names: Frame names to keep, in order.
        extra_names: Extra columns to keep, in order.
        bounds: Explicit kept interval [s], or None for the motion threshold.
        samples: Points after resampling.
        rel_threshold: Motion threshold as a fraction of the peak speed.
    """
    t = col["t"]
    pos = np.column_stack([col["x"], col["y"], col["z"]])
    ext = np.column_stack([col[c] for c in extra_names]) if extra_names else np.zeros((t.size, 0))
    auto = bounds is None
    if bounds is None:
        bounds = motion_bounds(t, pos, q, rel_threshold)
    s, p2, q2, e2 = resample(t, pos, q, ext, bounds, samples, source=str(csv_path))
    _check_moves_near_frames(csv_path, p2, q2, frames, bounds)
    return Demonstration(
        name=csv_path.stem,
        s=s,
        position=p2,
        quaternion=q2,
        extras={n: e2[:, i] for i, n in enumerate(extra_names)},
        frames={n: frames[n] for n in frame_names},
        bounds=(float(bounds[0]), float(bounds[1])),
        auto_trimmed=auto,
    )
