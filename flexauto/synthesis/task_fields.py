"""The fields of a synthesis task, read and checked one by one: the trajectory arrays, the
``task``, ``robot`` and ``scene`` tables of ``task.toml`` (required DOF and samples, the grip
and where the wrench acts, the base pose, the scene MJCF), the frames a ``traj.npz`` stores,
and the path steps the kinematic tests sample. Each bad value is a
:class:`~flexauto.errors.SynthesisError` naming it and where it came from (``where``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from flexauto.errors import SynthesisError
from flexauto.files import unit_quaternions
from flexauto.geometry import SE3

__all__ = [
    "checked_trajectory",
    "config_base_pose",
    "config_scene_file",
    "config_vector",
    "dof_and_samples",
    "frames_from_json",
    "grip_and_wrench_active",
    "sample_and_waypoint_indices",
]


def frames_from_json(text: str, where: str) -> dict[str, SE3]:
    """The ``frames.json`` content stored in a ``traj.npz`` (``frames_json``)."""
    try:
        raw = json.loads(text)
        frames = raw.get("frames", raw)
        return {
            str(n): SE3.from_pos_quat(f["position"], f["quaternion"]) for n, f in frames.items()
        }
    except (json.JSONDecodeError, AttributeError, KeyError, TypeError, ValueError) as exc:
        raise SynthesisError(f"{where}: frames_json is malformed ({exc!r})") from None


def config_vector(
    raw: dict[str, Any], key: str, n: int, where: str, default: Any = None
) -> np.ndarray:
    val = raw.get(key, default)
    try:
        arr = np.asarray(val, dtype=float).reshape(n)
    except (TypeError, ValueError):
        raise SynthesisError(f"{where}: {key} = {val!r} must be {n} numbers") from None
    if not np.all(np.isfinite(arr)):
        raise SynthesisError(f"{where}: {key} = {val!r} must be finite")
    return arr


def checked_trajectory(
    t: npt.ArrayLike, position: npt.ArrayLike, quaternion: npt.ArrayLike, where: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time [s] (T,), tcp position [m] (T, 3) and unit quaternion (T, 4), checked.

    Raises:
        SynthesisError: Shapes disagree, fewer than 2 steps, a non-finite value, or a
            quaternion of norm < 0.5.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    pos = np.asarray(position, dtype=float)
    quat = np.asarray(quaternion, dtype=float)
    T = t.size
    if T < 2 or pos.shape != (T, 3) or quat.shape != (T, 4):
        raise SynthesisError(
            f"{where}: trajectory needs t (T,), position (T, 3), quaternion (T, 4) with "
            f"T >= 2; got {t.shape}, {pos.shape}, {quat.shape}"
        )
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise SynthesisError(f"{where}: trajectory contains NaN or infinite values")
    norms = np.linalg.norm(quat, axis=1)
    if np.any(norms < 0.5):
        k = int(np.argmin(norms))
        raise SynthesisError(f"{where}: quaternion at step {k} has norm {norms[k]:.3g}")
    return t, pos, quat / norms[:, None]


def dof_and_samples(task: dict[str, Any], where: str) -> tuple[int, int]:
    """``task.required_dof`` (1..6, default 6) and ``task.samples`` (>= 2, default 20).

    Raises:
        SynthesisError: Either is not an integer in its range.
    """
    dof = task.get("required_dof", 6)
    if not isinstance(dof, int) or isinstance(dof, bool) or not 1 <= dof <= 6:
        raise SynthesisError(f"{where}: task.required_dof = {dof!r} must be an integer 1..6")
    samples = task.get("samples", 20)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 2:
        raise SynthesisError(f"{where}: task.samples = {samples!r} must be an integer >= 2")
    return dof, samples


def grip_and_wrench_active(
    task: dict[str, Any], grip: npt.ArrayLike | None, T: int, where: str
) -> tuple[np.ndarray | None, np.ndarray]:
    """The gripper command (T,) or None, and where the task wrench acts (T,) bool.

    Raises:
        SynthesisError: ``grip`` has another length than the trajectory, or
            ``task.wrench_while`` is not ``'grip'`` or needs a grip array that is missing.
    """
    g = None if grip is None else np.asarray(grip, dtype=float).reshape(-1)
    if g is not None and g.size != T:
        raise SynthesisError(f"{where}: grip has {g.size} steps, the trajectory {T}")
    active = np.ones(T, dtype=bool)
    wrench_while = task.get("wrench_while")
    if wrench_while is not None:
        if wrench_while != "grip":
            raise SynthesisError(f"{where}: task.wrench_while = {wrench_while!r}; only 'grip'")
        if g is None:
            raise SynthesisError(
                f"{where}: task.wrench_while = 'grip' but the trajectory has no grip array"
            )
        active = g > 0.5
    return g, active


def config_base_pose(robot: dict[str, Any], where: str) -> SE3:
    """The robot base pose (world) from ``robot.base_position`` [m] and ``base_quaternion``.

    Raises:
        SynthesisError: Either entry is malformed.
    """
    return SE3.from_pos_quat(
        config_vector(robot, "base_position", 3, f"{where}: robot", [0.0, 0.0, 0.0]),
        unit_quaternions(
            config_vector(robot, "base_quaternion", 4, f"{where}: robot", [1.0, 0.0, 0.0, 0.0]),
            f"{where}: robot.base_quaternion",
            SynthesisError,
        ),
    )


def config_scene_file(scene: dict[str, Any], root: Path | None, where: str) -> Path | None:
    """The scene MJCF of ``scene.mjcf`` (relative to ``root``); without one the folder's
    ``scene.xml`` where there is one (as ``run`` reads the scene folder), else None.

    Raises:
        SynthesisError: The file does not exist.
    """
    if "mjcf" not in scene:
        default = None if root is None else root / "scene.xml"
        return default if default is not None and default.is_file() else None
    scene_xml = Path(scene["mjcf"])
    if not scene_xml.is_absolute() and root is not None:
        scene_xml = root / scene_xml
    if not scene_xml.is_file():
        raise SynthesisError(f"{where}: scene.mjcf = {scene['mjcf']!r}: no file {scene_xml}")
    return scene_xml


def sample_and_waypoint_indices(
    T: int, samples: int, waypoints: int
) -> tuple[np.ndarray, np.ndarray]:
    """Evenly spread step indices: the samples (S,) and the waypoints with them (W,)."""
    s_idx = np.unique(np.round(np.linspace(0, T - 1, min(samples, T))).astype(int))
    w_idx = np.unique(
        np.concatenate([np.round(np.linspace(0, T - 1, min(waypoints, T))).astype(int), s_idx])
    )
    return s_idx, w_idx
