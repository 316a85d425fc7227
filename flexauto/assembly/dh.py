"""The robot's Denavit–Hartenberg table, generated from its model.

Convention: modified D-H (Craig; Khalil–Kleinfinger without the tree parameters) with an
explicit ``base`` transform (robot base -> D-H frame 1) and ``tool`` transform (frame n ->
tcp), so the table is exact for any module geometry. Row ``i`` holds
``(alpha_{i-1}, a_{i-1}, theta_i, d_i)`` and ``T_{i-1,i} = Rx(alpha) Tx(a) Rz(theta) Tz(d)``;
the joint variable adds to ``theta`` (revolute) or ``d`` (prismatic).

The standard notation is not unique for some relative axis orientations (the problem the
paper's extended convention, its refs. [7], [8], resolves). These rules make it unique:

1. skew axes: ``x_i`` along the common normal from axis i to axis i+1, origin at its foot;
2. intersecting axes: ``x_i = z_i × z_{i+1}``, origin at the intersection (a = 0);
3. parallel axes: the common normal through the previous frame's origin (d_i = 0), the
   first joint's normal through that joint's own frame origin;
4. coincident axes and the last joint: ``x_i`` is ``x_{i-1}`` made perpendicular to ``z_i``
   (theta offset 0), origin at the foot of the previous normal.

Only the joints that move the tcp are in the table (gripper fingers are not).
Written by hand: no maintained library derives D-H parameters from joint axes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from flexauto.assembly.pinocchio_model import RobotModel
from flexauto.geometry import SE3, rot_x, rot_z

__all__ = ["DHRow", "DHTable", "dh_table"]

_EPS = 1e-9


@dataclass(frozen=True)
class DHRow:
    """One row: ``alpha_{i-1}`` [rad], ``a_{i-1}`` [m], ``theta_i`` [rad], ``d_i`` [m]."""

    joint: str
    kind: Literal["revolute", "prismatic"]
    alpha: float
    a: float
    theta: float
    d: float

    def transform(self, q: float) -> SE3:
        """``Rx(alpha) Tx(a) Rz(theta + q) Tz(d)`` (prismatic: ``d + q``)."""
        theta = self.theta + (q if self.kind == "revolute" else 0.0)
        d = self.d + (q if self.kind == "prismatic" else 0.0)
        Rx, Rz = rot_x(self.alpha), rot_z(theta)
        return SE3(Rx @ Rz, Rx @ (np.array([self.a, 0.0, 0.0]) + Rz @ np.array([0.0, 0.0, d])))


@dataclass(frozen=True, eq=False)
class DHTable:
    """A D-H table with base and tool transforms.

    Attributes:
        rows: One row per joint on the tcp chain.
        base: Robot base -> D-H frame 1 at q = 0.
        tool: D-H frame n -> tcp.
        joint_indices: Index of each row's joint in the model's configuration vector.
    """

    rows: tuple[DHRow, ...]
    base: SE3
    tool: SE3
    joint_indices: tuple[int, ...]

    def forward(self, q: npt.ArrayLike) -> SE3:
        """tcp pose for the full configuration ``q`` (model order).  # q: (nq,)"""
        qv = np.asarray(q, dtype=float)
        T = self.base
        for row, idx in zip(self.rows, self.joint_indices, strict=True):
            T = T @ row.transform(float(qv[idx]))
        return T @ self.tool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (the content of ``dh.json``)."""
        return {
            "convention": "modified D-H (Craig): T = Rx(alpha) Tx(a) Rz(theta + q) Tz(d + q)",
            "units": {"alpha": "rad", "a": "m", "theta": "rad", "d": "m"},
            "rows": [vars(r) for r in self.rows],
            "base": {"matrix": self.base.as_matrix().tolist()},
            "tool": {"matrix": self.tool.as_matrix().tolist()},
        }

    def __repr__(self) -> str:
        return f"DHTable({len(self.rows)} joints: {', '.join(r.joint for r in self.rows)})"


def _perp(v: np.ndarray, z: np.ndarray) -> np.ndarray | None:
    w = v - (v @ z) * z
    n = np.linalg.norm(w)
    return w / n if n > _EPS else None


def _carry(prev_x: np.ndarray | None, z: np.ndarray) -> np.ndarray:
    """``prev_x`` made perpendicular to ``z``, or any perpendicular when that fails."""
    x = _perp(prev_x, z) if prev_x is not None else None
    return x if x is not None else _any_perp(z)


def _any_perp(z: np.ndarray) -> np.ndarray:
    trial = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = _perp(trial, z)
    assert x is not None
    return x


def _frames(points: list[np.ndarray], axes: list[np.ndarray]) -> list[SE3]:
    n = len(axes)
    origins: list[np.ndarray] = []
    xs: list[np.ndarray] = []
    for i in range(n):
        z, p = axes[i], points[i]
        prev_o = origins[-1] if origins else p
        prev_x = xs[-1] if xs else None
        if i == n - 1:
            o = p + ((prev_o - p) @ z) * z if origins else p
            x = _carry(prev_x, z)
        else:
            z2, p2 = axes[i + 1], points[i + 1]
            cross = np.cross(z, z2)
            if np.linalg.norm(cross) > _EPS:  # skew or intersecting
                w = p - p2
                b, d, e = z @ z2, z @ w, z2 @ w
                denom = 1.0 - b * b
                s = (b * e - d) / denom
                t = (e - b * d) / denom
                c1, c2 = p + s * z, p2 + t * z2
                o = c1
                gap = c2 - c1
                x = (
                    gap / np.linalg.norm(gap)
                    if np.linalg.norm(gap) > _EPS
                    else cross / np.linalg.norm(cross)
                )
            else:  # parallel or coincident
                o = p + ((prev_o - p) @ z) * z
                normal = _perp(p2 - o, z)
                x = normal if normal is not None else _carry(prev_x, z)
        origins.append(o)
        xs.append(x)
    return [
        SE3(np.column_stack([x, np.cross(z, x), z]), o)
        for x, z, o in zip(xs, axes, origins, strict=True)
    ]


def _angle(u: np.ndarray, v: np.ndarray, about: np.ndarray) -> float:
    return _clean(float(np.arctan2(np.cross(u, v) @ about, u @ v)))


def _clean(x: float) -> float:
    """Round-off (below 1e-12) to an exact zero, so tables read 0 rather than -0.000000."""
    return 0.0 if abs(x) < 1e-12 else x


def dh_table(robot: RobotModel) -> DHTable:
    """The D-H table of ``robot`` (rules in the module docstring)."""
    model, data = robot.model, robot.data()
    q0 = np.zeros(model.nq)
    pin.framesForwardKinematics(model, data, q0)
    chain = [info for info in robot.assembly.joints if info.on_tcp_chain]
    jids = [model.getJointId(info.name) for info in chain]
    points = [np.array(data.oMi[j].translation) for j in jids]
    axes = [np.array(data.oMi[j].rotation[:, 2]) for j in jids]
    frames = _frames(points, axes)
    rows = []
    for i, (info, F) in enumerate(zip(chain, frames, strict=True)):
        if i == 0:
            rows.append(DHRow(info.name, info.joint.kind, 0.0, 0.0, 0.0, 0.0))
            continue
        P = frames[i - 1]
        xp, zp, x, z = P.rotation[:, 0], P.rotation[:, 2], F.rotation[:, 0], F.rotation[:, 2]
        delta = F.translation - P.translation
        rows.append(
            DHRow(
                info.name,
                info.joint.kind,
                _angle(zp, z, xp),
                _clean(float(delta @ xp)),
                _angle(xp, x, z),
                _clean(float(delta @ z)),
            )
        )
    tcp0 = data.oMf[robot.tcp_frame]
    tool = frames[-1].inverse() @ SE3(tcp0.rotation, tcp0.translation)
    indices = tuple(model.joints[j].idx_q for j in jids)
    return DHTable(tuple(rows), frames[0], tool, indices)
