"""A family of generated tasks: frames that move independently, and the motion they imply.

Used to measure whether a task model *generalizes*: a task is shown a few times in random
situations (frame poses), and the model is asked for situations nobody showed. Every task is a
sequence of *pieces*, each fixed to one task frame (e.g. "leave the start, fixed to A", "go down
onto the target, fixed to B"); between two pieces the tool moves from where one ends to where
the next begins (minimum-jerk position, slerp orientation). Frames are drawn independently:
position within ``offset`` of a nominal place, turned up to ``yaw`` about the vertical and up to
``tilt`` about the two horizontal axes.

Shapes: ``reach`` (A -> descend onto B), ``arc`` (A -> an arc around B's axis), ``place`` (A ->
grasp at B -> place at C, with a ``grip`` column), ``press`` (A -> a straight pressing stroke
along B's x axis). :meth:`TaskFamily.ground_truth` gives the motion that generated a context,
:meth:`TaskFamily.write_demos` a demonstration folder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from flexauto.demos.io import write_csv, write_frames_json
from flexauto.demos.synthetic import GroundTruth, HumanVariation, demonstrate
from flexauto.errors import DemoError
from flexauto.geometry import SE3

__all__ = ["SHAPES", "Piece", "TaskFamily"]

SHAPES = ("reach", "arc", "place", "press")
_DOWN = Rotation.from_euler("x", np.pi)  # tool z pointing down the frame's z


def _minjerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


@dataclass(frozen=True)
class Piece:
    """A part of the motion fixed to one frame.

    Attributes:
        frame: Frame name.
        s0: Phase where it begins.
        s1: Phase where it ends.
        path: Local pose for the piece's own phase ``u`` in [0, 1]: positions ``(M, 3)`` [m]
            and rotations (scipy ``Rotation`` of length ``M``) in the frame.
    """

    frame: str
    s0: float
    s1: float
    path: Callable[[np.ndarray], tuple[np.ndarray, Rotation]]


def _line(a: tuple[float, ...], b: tuple[float, ...], rot: Rotation):
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)

    def path(u: np.ndarray) -> tuple[np.ndarray, Rotation]:
        w = _minjerk(u)[:, None]
        return pa + w * (pb - pa), Rotation.concatenate([rot] * u.size)

    return path


def _arc(radius: float, height: float, a0: float, a1: float):
    def path(u: np.ndarray) -> tuple[np.ndarray, Rotation]:
        ang = a0 + _minjerk(u) * (a1 - a0)
        pos = np.column_stack(
            [radius * np.cos(ang), radius * np.sin(ang), np.full_like(ang, height)]
        )
        return pos, Rotation.from_euler("z", ang[:, None]) * _DOWN

    return path


_NOMINAL = {"A": (0.42, -0.18, 0.20), "B": (0.50, 0.12, 0.20), "C": (0.60, -0.02, 0.25)}


@dataclass(frozen=True)
class TaskFamily:
    """One generated task and the distribution of its situations.

    Attributes:
        shape: One of :data:`SHAPES`.
        offset: Largest displacement of a frame from its nominal place, per axis [m].
        yaw: Largest turn about the vertical [rad].
        tilt: Largest turn about each horizontal axis [rad].
        noise: Human variation of the demonstrations (1 mm, 1 deg by default).
        duration: Nominal motion duration [s].
    """

    shape: str = "reach"
    offset: tuple[float, float, float] = (0.04, 0.04, 0.02)
    yaw: float = float(np.deg2rad(60.0))
    tilt: float = float(np.deg2rad(10.0))
    noise: HumanVariation = field(
        default_factory=lambda: HumanVariation(
            path_std=0.001, angle_std=float(np.deg2rad(1.0)), tremor=0.0003, speed=0.1
        )
    )
    duration: float = 4.0

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise DemoError(f"task shape {self.shape!r} is unknown; known: {list(SHAPES)}")

    @property
    def frame_names(self) -> tuple[str, ...]:
        return ("A", "B", "C") if self.shape == "place" else ("A", "B")

    def pieces(self) -> tuple[Piece, ...]:
        """The frame-fixed parts of the motion, in phase order."""
        down = _DOWN
        start = Piece("A", 0.0, 0.2, _line((0.05, 0.0, 0.02), (0.05, 0.0, 0.09), down))
        if self.shape == "reach":
            tilted = Rotation.from_euler("y", 0.3) * down
            rest = [Piece("B", 0.5, 1.0, _line((0.06, 0.03, 0.10), (0.06, 0.03, 0.01), tilted))]
        elif self.shape == "arc":
            rest = [Piece("B", 0.45, 1.0, _arc(0.07, 0.03, -0.6, 1.4))]
        elif self.shape == "press":
            pen = Rotation.from_euler("y", -0.2) * down
            rest = [
                Piece("B", 0.45, 0.55, _line((-0.06, 0.02, 0.06), (-0.06, 0.02, 0.0), pen)),
                Piece("B", 0.55, 1.0, _line((-0.06, 0.02, 0.0), (0.07, 0.02, 0.0), pen)),
            ]
        else:  # place
            rest = [
                Piece("B", 0.35, 0.5, _line((0.0, 0.04, 0.08), (0.0, 0.04, 0.01), down)),
                Piece("C", 0.75, 1.0, _line((0.05, 0.0, 0.09), (0.05, 0.0, 0.02), down)),
            ]
        return (start, *rest)

    def fixed(self, s: np.ndarray) -> np.ndarray:
        """Whether each phase lies in a frame-fixed piece (not a transit between frames)."""
        s = np.asarray(s, dtype=float)
        return np.any([(s >= p.s0) & (s <= p.s1) for p in self.pieces()], axis=0)

    def context(self, rng: np.random.Generator) -> dict[str, SE3]:
        """Frame poses of one situation drawn from the family's distribution."""
        out = {}
        for name in self.frame_names:
            pos = np.asarray(_NOMINAL[name]) + rng.uniform(-1, 1, 3) * np.asarray(self.offset)
            ang = rng.uniform(-1, 1, 3) * np.array([self.tilt, self.tilt, self.yaw])
            R = Rotation.from_euler("xyz", ang).as_matrix()
            out[name] = SE3(R, pos)
        return out

    def ground_truth(self, frames: dict[str, SE3]) -> GroundTruth:
        """The motion that this situation generates, as a function of the phase."""
        pieces = self.pieces()
        place = self.shape == "place"

        def world(p: Piece, u: np.ndarray) -> tuple[np.ndarray, Rotation]:
            f = frames[p.frame]
            pos, rot = p.path(u)
            return pos @ f.rotation.T + f.translation, Rotation.from_matrix(f.rotation) * rot

        def motion(s: np.ndarray) -> dict[str, np.ndarray]:
            s = np.asarray(s, dtype=float)
            pos = np.empty((s.size, 3))
            quat = np.empty((s.size, 4))
            for i, p in enumerate(pieces):
                m = (s >= p.s0) & (s <= p.s1) if i == 0 else (s > p.s0) & (s <= p.s1)
                if m.any():
                    wp, wr = world(p, (s[m] - p.s0) / (p.s1 - p.s0))
                    pos[m], quat[m] = wp, wr.as_quat()
                if i + 1 < len(pieces):
                    q = pieces[i + 1]
                    m = (s > p.s1) & (s <= q.s0)
                    if m.any():
                        pa, ra = world(p, np.ones(1))
                        pb, rb = world(q, np.zeros(1))
                        w = _minjerk((s[m] - p.s1) / (q.s0 - p.s1))
                        pos[m] = pa + w[:, None] * (pb - pa)
                        key = Rotation.concatenate([ra, rb])
                        quat[m] = Slerp([0.0, 1.0], key)(w).as_quat()
            out = {"position": pos, "quaternion": quat[:, [3, 0, 1, 2]]}
            if place:
                out["grip"] = ((s >= 0.5) & (s < 0.75)).astype(float)
            return out

        return motion

    def demonstration(
        self, frames: dict[str, SE3], rng: np.random.Generator
    ) -> dict[str, np.ndarray]:
        """One noisy demonstration (CSV columns) of the situation ``frames``."""
        return demonstrate(self.ground_truth(frames), self.duration, rng, self.noise)

    def write_demos(
        self, folder: str | Path, n: int, rng: np.random.Generator, prefix: str = "demo"
    ) -> list[dict[str, SE3]]:
        """Write ``n`` demonstrations in random situations; returns their frames."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        contexts = []
        for i in range(n):
            frames = self.context(rng)
            write_csv(folder / f"{prefix}_{i:02d}.csv", self.demonstration(frames, rng))
            write_frames_json(folder / f"{prefix}_{i:02d}.frames.json", frames)
            contexts.append(frames)
        return contexts

    def __repr__(self) -> str:
        return (
            f"TaskFamily({self.shape!r}, frames={list(self.frame_names)}, offset "
            f"{[round(1e3 * o) for o in self.offset]} mm, yaw +-{np.degrees(self.yaw):.0f} deg, "
            f"tilt +-{np.degrees(self.tilt):.0f} deg)"
        )
