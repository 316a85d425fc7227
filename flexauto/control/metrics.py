"""Run metrics, computed from a run log (``log.npz`` arrays) alone.

Position error is the distance between the controller's tcp (forward kinematics of the
measured arm joints, tool joints nominal: the pen's housing frame) and the commanded
reference (offset into the surface where the tool presses); orientation error is the angle
of ``o_r ⊗ o⁻¹`` (or, for a free tool axis, the angle between the tool axes).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["angle_between", "held_at_limit", "orientation_errors", "run_metrics", "stats"]


def orientation_errors(
    quat_ref: npt.ArrayLike, quat: npt.ArrayLike, free_tool_axis: bool = False
) -> np.ndarray:
    """Rotation angle between each pair of quaternions (w, x, y, z) [rad].  # (K,)"""
    a = np.asarray(quat_ref, dtype=float)
    b = np.asarray(quat, dtype=float)
    if free_tool_axis:
        return angle_between(_z_axis(a), _z_axis(b))
    # relative rotation a ⊗ b*: angle = 2 atan2(|vec|, |w|) (arccos of the dot product loses
    # half the digits near zero)
    w = np.abs(np.sum(a * b, axis=-1))
    vec = -a[..., :1] * b[..., 1:] + b[..., :1] * a[..., 1:] - np.cross(a[..., 1:], b[..., 1:])
    return 2.0 * np.arctan2(np.linalg.norm(vec, axis=-1), w)


def angle_between(u: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
    """Angle between rows of unit vectors [rad].  # (K,)"""
    u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
    c = np.sum(u * v, axis=-1)
    s = np.linalg.norm(np.cross(u, v), axis=-1)
    return np.arctan2(s, c)


def _z_axis(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def stats(values: npt.ArrayLike, scale: float = 1.0) -> dict[str, float]:
    """``{"rms", "max", "mean"}`` of ``values * scale`` (NaN when empty)."""
    v = np.asarray(values, dtype=float) * scale
    if v.size == 0:
        return {"rms": float("nan"), "max": float("nan"), "mean": float("nan")}
    return {
        "rms": float(np.sqrt(np.mean(v**2))),
        "max": float(np.max(np.abs(v))),
        "mean": float(np.mean(v)),
    }


def run_metrics(
    log: Mapping[str, np.ndarray],
    peak_torque: npt.ArrayLike,
    target_force: float = 0.0,
    force_tolerance: float = 5.0,
    free_tool_axis: bool = False,
    drive_torque: tuple[np.ndarray | None, str, np.ndarray] | None = None,
) -> dict[str, Any]:
    """Tracking, torque and contact metrics of a run log.

    Args:
        log: Arrays ``phase, ref_index, tcp_position, tcp_quaternion, ref_position,
            ref_quaternion, tau, force, contact`` as :class:`~flexauto.control.run.RunResult`
            logs them.
        peak_torque: Limit per model joint [N m] (0: passive).  # (nv,)
        target_force: Pressing force [N] (0: no pressing phase).
        force_tolerance: Accepted deviation from ``target_force`` [N].
        free_tool_axis: Orientation error without the rotation about the tool axis.
        drive_torque: None: the plant applies the logged (commanded) torques ``tau``,
            which the torque rules judge. Drives that close their own position loop
            (CAN modes 7, 8) never get ``tau``: ``(applied, source, resolution)``, the
            torque they report they applied per tick [N m] (``(T, nv)``, NaN: no report),
            where it comes from, and one reported step per joint [N m] (``(nv,)``); the
            rules judge ``applied`` (``torque.judged`` ``"applied"``), or, when it is None,
            nothing (``"none"``, ``source`` says why). ``torque.commanded`` keeps the
            controller's figures.
    """
    ref_index = np.asarray(log["ref_index"])
    track = ref_index >= 0
    pos_err = np.linalg.norm(log["tcp_position"] - log["ref_position"], axis=1)
    ori_err = orientation_errors(log["ref_quaternion"], log["tcp_quaternion"], free_tool_axis)
    pressing = track & (np.asarray(log["contact"]) >= 0.999)
    out: dict[str, Any] = {
        "tracking": {
            "ticks": int(track.sum()),
            "position_error_mm": stats(pos_err[track], 1e3),
            "orientation_error_deg": stats(ori_err[track], np.rad2deg(1.0)),
            # where the run ended: the last tracking tick (the last pose held) [mm]
            "final_position_error_mm": float(pos_err[track][-1] * 1e3) if track.any() else None,
        },
        "torque": _torque(log["tau"], peak_torque),
    }
    out["torque"]["held_at_limit"] = held_at_limit(
        log["t"], log["tau"], peak_torque, track, log.get("joint_names")
    )
    if drive_torque is not None:
        out["torque"] = _drive_torque(log, peak_torque, track, drive_torque, out["torque"])
    if pressing.any():
        out["pressing"] = {
            "ticks": int(pressing.sum()),
            "position_error_mm": stats(pos_err[pressing], 1e3),
            "orientation_error_deg": stats(ori_err[pressing], np.rad2deg(1.0)),
        }
        f = np.asarray(log["force"])[pressing]
        out["contact_force"] = _contact_force(f, target_force, force_tolerance)
    return out


def _torque(
    tau: np.ndarray, peak_torque: npt.ArrayLike, resolution: npt.ArrayLike = 0.0
) -> dict[str, Any]:
    """Peak torque per joint ``tau (T, nv)`` [N m] against its limit (0: passive joint),
    above it only by more than half a reported step ``resolution`` [N m]."""
    peak = np.asarray(peak_torque, dtype=float)
    slack = np.broadcast_to(np.asarray(resolution, dtype=float) / 2, peak.shape)
    active = peak > 0
    tau_peak = np.max(np.abs(tau), axis=0)
    return {
        "peak_nm": tau_peak.round(4).tolist(),
        "limit_nm": peak.tolist(),
        "peak_over_limit": np.where(active, tau_peak / np.where(active, peak, 1.0), 0.0)
        .round(4)
        .tolist(),
        "above_limit": bool(np.any(tau_peak[active] > peak[active] * (1 + 1e-9) + slack[active])),
    }


def _drive_torque(
    log: Mapping[str, np.ndarray],
    peak_torque: npt.ArrayLike,
    track: np.ndarray,
    drive_torque: tuple[np.ndarray | None, str, np.ndarray],
    commanded: dict[str, Any],
) -> dict[str, Any]:
    """``torque`` of a run whose drives close their own loop: the rules on what they applied
    (or on nothing), the controller's figures under ``commanded``."""
    applied, source, resolution = drive_torque
    kept = {k: commanded[k] for k in ("peak_nm", "peak_over_limit", "held_at_limit")}
    if applied is None:
        out = {k: commanded[k] for k in ("peak_nm", "limit_nm", "peak_over_limit")}
        return {**out, "judged": "none", "source": source, "commanded": kept}
    tau = np.where(np.isfinite(applied), applied, 0.0)  # (T, nv); a tick without a report: 0
    out = _torque(tau, peak_torque, resolution)
    out["held_at_limit"] = held_at_limit(
        log["t"], tau, peak_torque, track, log.get("joint_names"), resolution
    )
    return {**out, "judged": "applied", "source": source, "commanded": kept}


def held_at_limit(
    t: npt.ArrayLike,
    tau: npt.ArrayLike,
    peak_torque: npt.ArrayLike,
    tracking: npt.ArrayLike,
    names: npt.ArrayLike | None = None,
    resolution: npt.ArrayLike = 0.0,
) -> dict[str, Any]:
    """The longest stretch of tracking ticks a joint's torque sat at its limit (the
    controller clips its command there: the joint no longer gets what the control law asks).

    Args:
        t: Tick times [s].  # (T,)
        tau: Commanded torques [N m].  # (T, nv)
        peak_torque: Limit per model joint [N m] (0: passive, never counted).  # (nv,)
        tracking: Whether each tick tracks the task reference.  # (T,) bool
        names: Joint names (default ``joint <index>``).  # (nv,)
        resolution: One reported torque step per joint [N m] (a torque within half a step
            of the limit is at it; 0: exact values).  # (nv,)

    Returns:
        ``{"longest_s", "joint", "from_s"}``: its duration [s] (ticks x the tick period;
        0 when no joint sat at its limit while tracking), the joint and when it began [s].
    """
    t = np.asarray(t, dtype=float)
    peak = np.asarray(peak_torque, dtype=float)  # (nv,)
    size = np.abs(np.asarray(tau, dtype=float))  # (T, nv)
    slack = np.asarray(resolution, dtype=float) / 2
    at = (
        (size >= peak * (1 - 1e-9) - slack) & (peak > 0) & np.asarray(tracking, dtype=bool)[:, None]
    )
    out: dict[str, Any] = {"longest_s": 0.0, "joint": "", "from_s": float("nan")}
    if t.size < 2 or not at.any():
        return out
    dt = float(np.median(np.diff(t)))
    # per joint, the starts and ends of its runs of ticks at the limit
    edges = np.diff(np.pad(at.astype(np.int8), ((1, 1), (0, 0))), axis=0)  # (T+1, nv)
    start_j, start_k = np.nonzero(edges.T == 1)  # (joint, tick) of each run's first tick
    _, end_k = np.nonzero(edges.T == -1)  # in the same order: its tick after the last
    i = int(np.argmax(end_k - start_k))
    j, k = int(start_j[i]), int(end_k[i])
    label = f"joint {j}" if names is None else str(np.asarray(names)[j])
    longest, begun = (k - int(start_k[i])) * dt, float(t[start_k[i]])
    return {"longest_s": round(longest, 6), "joint": label, "from_s": round(begun, 6)}


def _contact_force(f: np.ndarray, target: float, tolerance: float) -> dict[str, float]:
    """Statistics of the pressing ticks' contact forces ``f`` [N] and the share within
    ``target`` +- ``tolerance`` [N]."""
    within = np.abs(f - target) <= tolerance
    return {
        "target_n": target,
        "tolerance_n": tolerance,
        "mean_n": float(f.mean()),
        "min_n": float(f.min()),
        "max_n": float(f.max()),
        "std_n": float(f.std()),
        "fraction_within": float(within.mean()),
    }
