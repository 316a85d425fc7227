"""The wrist-reach cut: the task poses a chain of joint centres cannot bring the wrist to.

The chain of joint centres ``P_0, P_1, ..., P_m`` of a revolute arm
(:mod:`flexauto.synthesis.centre_chain`) keeps ``P_0`` fixed in the world, the lengths
``d_i = |P_i - P_{i-1}|`` and ``P_m = T · w`` fixed in the tcp frame under every joint motion
(proof in :mod:`flexauto.synthesis.search`). :class:`WristPoses` holds the task's waypoints
with the kinematic stage's tolerances and gives the distances from ``P_0`` at which the wrist
must be; its verdict applies the polygon inequality on the chain (with each elbow's range of
angles) and the wrist's cone. :class:`WristReach` is the cut the search asks, per assembly.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from flexauto.assembly.ik import POSITION_TOL, ROTATION_TOL
from flexauto.modules.data import ModuleData
from flexauto.synthesis.centre_chain import CentreChain, ModuleGeometry, chain_to, joint_motion
from flexauto.synthesis.task import SynthesisTask

__all__ = ["CentreChain", "ModuleGeometry", "WristPoses", "WristReach", "chain_to", "joint_motion"]

FLOAT_SLACK = 1e-9  # [m], rounding of the transforms compared (far below any tolerance)


@dataclass(frozen=True, eq=False)
class WristPoses:
    """The task poses the wrist must follow, with the IK's acceptance tolerances.

    Every waypoint must be reached within ``POSITION_TOL`` / ``ROTATION_TOL`` (the kinematic
    stage's acceptance); with a free tool axis only the tool axis counts, so the wrist may be
    anywhere on a circle about it.

    Attributes:
        position: Waypoint tcp positions [m].  # (N, 3)
        rotation: Waypoint tcp orientations.  # (N, 3, 3)
        free_axis: Rotation about the tcp z axis left free.
        steps: The waypoints' trajectory steps.  # (N,)
        times: Their times [s].  # (N,)
    """

    position: np.ndarray
    rotation: np.ndarray
    free_axis: bool
    steps: np.ndarray
    times: np.ndarray

    @classmethod
    def of(cls, task: SynthesisTask) -> WristPoses:
        """The waypoints of ``task`` (the poses the kinematic stage must reach)."""
        steps = np.asarray(task.waypoint_indices, dtype=int)
        poses = [task.pose(int(k)) for k in steps]
        pos = np.array([p.translation for p in poses])
        rot = np.array([p.rotation for p in poses])
        return cls(pos, rot, bool(task.free_tool_axis), steps, np.asarray(task.t)[steps])

    def distances(self, first: npt.ArrayLike, wrist: npt.ArrayLike) -> tuple[np.ndarray, ...]:
        """Range of the wrist's distance from ``first`` at each waypoint, tolerances included.

        Args:
            first: First centre in the world [m].  # (3,)
            wrist: Last centres in their tcp frames, several at once [m].  # (K, 3)

        Returns:
            ``lo, hi``, the nearest and farthest distance per wrist and waypoint, widened by
            what the tolerances allow (see ``slack``).  # (K, N) each
        """
        c = np.asarray(first, dtype=float)
        w = np.atleast_2d(np.asarray(wrist, dtype=float))
        R, p = self.rotation, self.position
        if self.free_axis:
            z = R[:, :, 2]  # (N, 3)
            rho = np.hypot(w[:, 0], w[:, 1])[:, None]  # (K, 1)
            centre = p[None] + w[:, 2, None, None] * z[None]  # (K, N, 3)
            v = c - centre
            h = np.einsum("knj,nj->kn", v, z)
            s = np.linalg.norm(v - h[..., None] * z[None], axis=-1)
            lo = np.hypot(h, s - rho)
            hi = np.hypot(h, s + rho)
        else:
            pts = p[None] + np.einsum("nij,kj->kni", R, w)
            lo = hi = np.linalg.norm(pts - c, axis=-1)
        return lo, hi

    @staticmethod
    def slack(wrist_norm: npt.ArrayLike, tool_slack: float) -> np.ndarray:
        """How far the real wrist can be from the ideal one [m]: the position tolerance, the
        rotation tolerance's arc at the wrist's distance, the held tool joints, rounding."""
        r = np.asarray(wrist_norm, dtype=float) + tool_slack
        return POSITION_TOL + r * ROTATION_TOL + tool_slack + FLOAT_SLACK

    def verdict(self, chain: CentreChain) -> str:
        """Why no configuration of an arm with this chain reaches every waypoint ("" when
        the bounds allow it): the polygon inequality on the chain of centres (with each
        elbow's range of angles, if any), and the wrist's cone (see
        :mod:`flexauto.synthesis.search` for the proof)."""
        if not chain.supported:
            return ""
        w = chain.wrist
        e = float(self.slack(float(np.linalg.norm(w)), chain.slack))
        lo, hi = (x[0] for x in self.distances(chain.first, w))
        whole = range(len(chain.lengths))
        for span, how in _chains(chain, whole):
            bad = (lo - e > span[1]) | (hi + e < span[0])
            if bad.any():
                k = int(np.argmax(bad))
                near, far = (lo[k], hi[k]) if self.free_axis else (lo[k], lo[k])
                where = f"{near:.3f} m" if near == far else f"{near:.3f}-{far:.3f} m"
                return (
                    f"wrist centre {where} from the first joint centre at t={self.times[k]:.3f}"
                    f" s (step {self.steps[k]}); the joint centres between them span only "
                    f"{max(span[0], 0.0):.3f}-{span[1]:.3f} m{how}"
                )
        if chain.zone is None:
            return ""
        i, band_lo, band_hi, axis = chain.zone
        d = chain.lengths[i]
        R, P = self.rotation, self.position
        if self.free_axis:  # the wrist on a circle about the tool axis, its axis on a cone
            p = P + w[2] * R[:, :, 2]
            n = R[:, :, 2]
            psi = ROTATION_TOL + float(np.arccos(np.clip(axis[2], -1.0, 1.0)))
            e += float(np.hypot(w[0], w[1]))
        else:
            p = P + R @ w
            n = R @ axis
            psi = ROTATION_TOL
        psi += ANGLE_SLACK
        zlo, zhi = _zone_distances(
            chain.first, p, n, d, max(0.0, band_lo - psi), min(np.pi, band_hi + psi)
        )
        for rest, how in _chains(chain, range(i)):
            bad = (zlo - e > rest[1]) | (zhi + e < rest[0])
            if bad.any():
                k = int(np.argmax(bad))
                return (
                    f"wrist cone: at t={self.times[k]:.3f} s (step {self.steps[k]}) the centre "
                    f"before the wrist ({d:.3f} m from it, at "
                    f"{np.degrees(band_lo):.1f}-{np.degrees(band_hi):.1f} deg from its second "
                    f"axis) is {zlo[k]:.3f}-{zhi[k]:.3f} m from the first joint centre; the "
                    f"joint centres between them span {max(rest[0], 0.0):.3f}-{rest[1]:.3f} m"
                    f"{how}"
                )
        return ""


def _chains(chain: CentreChain, part: range) -> Iterator[tuple[tuple[float, float], str]]:
    """Spans of the segments ``part`` of the chain: exact lengths, then with each elbow
    inside ``part`` as one segment of a range of lengths (``|prev - next|`` at the elbow's
    angles: ``a^2 + b^2 - 2 a b cos(angle)``)."""
    segments = [(chain.lengths[j], chain.lengths[j]) for j in part]
    yield _interval_span(segments), ""
    for before, after, near, far in chain.elbows:
        if before not in part or after not in part:
            continue
        a, b = chain.lengths[before], chain.lengths[after]
        near, far = max(0.0, near - ANGLE_SLACK), min(np.pi, far + ANGLE_SLACK)
        low = np.sqrt(max(a * a + b * b - 2 * a * b * np.cos(near), 0.0))
        high = np.sqrt(max(a * a + b * b - 2 * a * b * np.cos(far), 0.0))
        rest = [(chain.lengths[j],) * 2 for j in part if j not in (before, after)]
        yield (
            _interval_span([*rest, (low, high)]),
            f" (with the elbow's angle {np.degrees(near):.1f}-{np.degrees(far):.1f} deg)",
        )


def _interval_span(segments: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """Distances a chain of segments of lengths in ``[lo, hi]`` can span: at most the sum of
    the ``hi``, at least ``max(0, max_i(lo_i - sum_(j != i) hi_j))`` (triangle inequality),
    widened by ``FLOAT_SLACK`` [m]."""
    total = float(sum(h for _, h in segments))
    low = max([0.0, *(lo - (total - h) for lo, h in segments)])
    return low - FLOAT_SLACK, total + FLOAT_SLACK


ANGLE_SLACK = 1e-7  # [rad]: rounding of the arccos of unit-vector products


def _zone_distances(
    c: np.ndarray, p: np.ndarray, n: np.ndarray, d: float, lo: float, hi: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest and farthest distance from ``c`` to the zone ``{p + d u : angle(u, n) in
    [lo, hi]}`` of the sphere of radius ``d`` about each ``p`` [m].  # p, n: (N, 3)

    ``|p + d u - c|^2 = d^2 + |v|^2 - 2 d |v| cos angle(u, v)`` with ``v = c - p``; over the
    zone ``angle(u, v)`` ranges from the distance of ``phi = angle(v, n)`` to ``[lo, hi]`` up
    to ``pi`` (when ``pi - phi`` lies in ``[lo, hi]``) or ``hi + phi`` / ``2 pi - lo - phi``.
    """
    v = c - p
    vn = np.linalg.norm(v, axis=-1)
    cos_phi = np.einsum("ij,ij->i", v, n) / np.maximum(vn, 1e-300)
    phi = np.arccos(np.clip(cos_phi, -1.0, 1.0))
    near = np.maximum(0.0, np.maximum(lo - phi, phi - hi))
    turn = np.pi - phi
    far = np.where(
        (lo <= turn) & (turn <= hi), np.pi, np.where(turn > hi, hi + phi, 2 * np.pi - lo - phi)
    )
    zlo = np.sqrt(np.maximum(d * d + vn * vn - 2 * d * vn * np.cos(near), 0.0))
    zhi = np.sqrt(np.maximum(d * d + vn * vn - 2 * d * vn * np.cos(far), 0.0))
    return zlo, zhi


class WristReach:
    """The wrist-reach test of assemblies of one module set for one task.

    Args:
        modules: The set's module types (indexed by the search).
        task: The task.
    """

    def __init__(self, modules: Sequence[ModuleData], task: SynthesisTask) -> None:
        self.geometry = [ModuleGeometry.of(m) for m in modules]
        self.poses = WristPoses.of(task)
        self.base_pose = task.base_pose

    def chain(self, kinds: Sequence[int]) -> CentreChain:
        """The chain of centres of the assembly of these module types, base first."""
        return CentreChain.of([self.geometry[k] for k in kinds], self.base_pose)

    def reason(self, kinds: Sequence[int]) -> str:
        """Why the assembly cannot follow the task ("" when the bounds allow it)."""
        return self.poses.verdict(self.chain(kinds))
