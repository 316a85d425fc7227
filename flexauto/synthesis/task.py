"""The synthesis task: a task trajectory plus the scene's ``task.toml``.

A :class:`SynthesisTask` holds everything the stages need and nothing they would have to load
again: the tcp path in the world, where the robot's base stands, how many DOF the task needs,
whether rotation about the tool axis is free, the task wrench along the path, the scene MJCF
and the names of the bodies the robot must not hit, and which path samples the kinematic tests
use. It is a plain picklable value, so worker processes receive it once.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from flexauto.errors import FlexautoError, SynthesisError
from flexauto.geometry import SE3, qmatrix
from flexauto.paths import data_dir
from flexauto.pbd.traj_file import read_traj
from flexauto.synthesis import scene_cache
from flexauto.synthesis.task_fields import (
    checked_trajectory,
    config_base_pose,
    config_scene_file,
    config_vector,
    dof_and_samples,
    frames_from_json,
    grip_and_wrench_active,
    sample_and_waypoint_indices,
)
from flexauto.task_toml import read_task_toml as _read_task_toml

if TYPE_CHECKING:
    from flexauto.pbd.events import TaskEvent

__all__ = ["DEFAULT_WAYPOINTS", "SynthesisTask", "scenes_dir"]

DEFAULT_WAYPOINTS = 100  # joint-path waypoints along the task (toppra wants about 100)


def scenes_dir() -> Path:
    """The shipped ``scenes/`` folder of the repository."""
    return data_dir("scenes")


@dataclass(frozen=True, eq=False)
class SynthesisTask:
    """What the robot must do, in the world frame.

    Attributes:
        name: Task name (from ``task.toml``).
        t: Time of the task trajectory [s].  # (T,)
        position: Tcp position [m].  # (T, 3)
        quaternion: Tcp orientation ``(w, x, y, z)``, unit.  # (T, 4)
        grip: Gripper command in [0, 1] (1 = closed), or None.  # (T,)
        base_pose: Pose of the robot's mounting frame in the world.
        required_dof: Actuated arm joints the task needs.
        free_tool_axis: Whether rotation about the tcp z axis is free (an axially symmetric tool).
        wrench: What the tool exerts on the workpiece, tcp frame [N, N m].  # (6,)
        wrench_active: Where along the path the wrench acts.  # (T,) bool
        sample_indices: Indices of the poses the kinematic tests sample.  # (S,)
        waypoint_indices: Indices of the joint-path waypoints (a superset of the samples).  # (W,)
        scene_xml: Scene MJCF (radians), or None for an empty world.
        collision_bodies: Scene bodies the robot must not hit.
        source: Where the task came from (for reports).
        folder: Folder of the ``task.toml`` (the scene folder for the closed-loop run), if any.
        frames: Task frame poses (world) the trajectory was reproduced for; they move the
            scene's bodies of the same names (a new door pose, new pick/place locations).
    """

    name: str
    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    grip: np.ndarray | None
    base_pose: SE3
    required_dof: int
    free_tool_axis: bool
    wrench: np.ndarray
    wrench_active: np.ndarray
    sample_indices: np.ndarray
    waypoint_indices: np.ndarray
    scene_xml: Path | None
    collision_bodies: tuple[str, ...]
    source: str = ""
    folder: Path | None = None
    frames: dict[str, SE3] | None = None

    @classmethod
    def from_arrays(
        cls,
        t: npt.ArrayLike,
        position: npt.ArrayLike,
        quaternion: npt.ArrayLike,
        config: dict[str, Any],
        *,
        grip: npt.ArrayLike | None = None,
        root: Path | None = None,
        source: str = "",
        waypoints: int = DEFAULT_WAYPOINTS,
    ) -> SynthesisTask:
        """From trajectory arrays and the parsed content of a ``task.toml``.

        Args:
            t: Time [s].  # (T,)
            position: Tcp position [m].  # (T, 3)
            quaternion: Tcp quaternion ``(w, x, y, z)``.  # (T, 4)
            config: ``task.toml`` as a dict (tables ``task``, ``robot``, ``scene``).
            grip: Optional gripper command.  # (T,)
            root: Folder that relative paths in ``config`` refer to.
            source: Description for reports (e.g. the file names).
            waypoints: Joint-path waypoints to use along the task.

        Raises:
            SynthesisError: A missing or malformed entry, naming it and ``source``.
        """
        where = source or "task configuration"
        t, pos, quat = checked_trajectory(t, position, quaternion, where)
        T = t.size
        task = config.get("task", {})
        robot = config.get("robot", {})
        scene = config.get("scene", {})
        dof, samples = dof_and_samples(task, where)
        wrench = config_vector(task, "wrench", 6, f"{where}: task", [0.0] * 6)
        g, active = grip_and_wrench_active(task, grip, T, where)
        base = config_base_pose(robot, where)
        scene_xml = config_scene_file(scene, root, where)
        if scene_xml is not None:
            from flexauto.backends.scene import check_object_mass  # loads MuJoCo: only here

            check_object_mass(scene_xml, config, where, SynthesisError)
        bodies = scene.get("collision_bodies", [])
        if not isinstance(bodies, list) or not all(isinstance(b, str) for b in bodies):
            raise SynthesisError(f"{where}: scene.collision_bodies = {bodies!r} must be names")
        s_idx, w_idx = sample_and_waypoint_indices(T, samples, waypoints)
        return cls(
            name=str(task.get("name", "task")),
            t=t,
            position=pos,
            quaternion=quat,
            grip=g,
            base_pose=base,
            required_dof=dof,
            free_tool_axis=bool(task.get("free_tool_axis_rotation", False)),
            wrench=wrench,
            wrench_active=active,
            sample_indices=s_idx,
            waypoint_indices=w_idx,
            scene_xml=scene_xml,
            collision_bodies=tuple(bodies),
            source=source,
            folder=root,
        )

    @classmethod
    def from_files(cls, traj: Path | str, config: Path | str | None = None) -> SynthesisTask:
        """From a ``traj.npz`` and a ``task.toml`` (defaults when ``config`` is None).

        Raises:
            SynthesisError: A file is missing or malformed (the message names it).
        """
        traj, raw, root = Path(traj), {}, None
        if config is not None:
            raw, root = read_task_toml(config), Path(config).resolve().parent
        data = read_traj(traj, SynthesisError)
        task = cls.from_arrays(
            data["t"], data["position"], data["quaternion"], raw,
            grip=data.get("grip"), root=root, source=f"{traj} + {config or 'defaults'}",
        )  # fmt: skip
        if "frames_json" in data:
            task = replace(task, frames=frames_from_json(str(data["frames_json"]), str(traj)))
        return task

    @classmethod
    def from_scene(cls, name: str, folder: Path | None = None) -> SynthesisTask:
        """The task of a shipped scene (``scenes/<name>/``).

        Uses the scene's ``traj.npz`` when it has one, else reproduces the trajectory from the
        scene's demonstrations for its ``frames.json`` with the trajectory generator
        (:class:`flexauto.pbd.TaskModel`).

        Raises:
            SynthesisError: No such scene, or its files are invalid.
        """
        base = folder or scenes_dir()
        root = base / name
        cfg_path = root / "task.toml"
        if not cfg_path.is_file():
            known = sorted(p.parent.name for p in base.glob("*/task.toml")) if base.is_dir() else []
            raise SynthesisError(f"scene {name!r}: no {cfg_path}; known scenes: {known}")
        if (root / "traj.npz").is_file():
            return cls.from_files(root / "traj.npz", cfg_path)
        raw = read_task_toml(cfg_path)
        task = raw.get("task", {})
        demos_dir, frames, key = _reproduction_inputs(root, raw)
        got = None if key is None else scene_cache.load(key)
        if got is None:
            from flexauto.pbd.events import events_from_task

            got = _reproduce_scene(name, demos_dir, frames, task.get("duration"),
                                   events_from_task(task, str(root / "task.toml")))  # fmt: skip
            if key is not None:
                scene_cache.store(key, got)
        learned = "".join(f"; learn's warning: {n}" for n in got.notes)
        label = f"scenes/{name}" if folder is None and len(Path(name).parts) == 1 else str(root)
        return cls.from_arrays(
            got.t, got.position, got.quaternion, raw, grip=got.grip, root=root,
            source=f"{label} (reproduced from {got.n_demos} demonstrations{learned})",
        )  # fmt: skip

    @property
    def n_steps(self) -> int:
        """Trajectory steps ``T``."""
        return int(self.t.size)

    @functools.cached_property
    def _rotations(self) -> np.ndarray:
        """Rotation matrices of every step, computed once (``pose`` is called per IK solve).
        # (T, 3, 3)"""
        q = np.asarray(self.quaternion, dtype=float)
        return qmatrix(q / np.linalg.norm(q, axis=1, keepdims=True))

    def pose(self, k: int) -> SE3:
        """The tcp pose at step ``k``."""
        return SE3.from_owned(self._rotations[k].copy(), np.array(self.position[k], dtype=float))

    def world_wrench(self, k: int, rotation: npt.ArrayLike | None = None) -> np.ndarray:
        """The wrench the tool exerts at step ``k``, world axes ``(f, m)`` [N, N m].  # (6,)

        Args:
            k: Step index.
            rotation: Tcp orientation to express it with (default: the task's at ``k``).
        """
        if not self.wrench_active[k]:
            return np.zeros(6)
        R = self.pose(k).rotation if rotation is None else np.asarray(rotation, dtype=float)
        return np.concatenate([R @ self.wrench[:3], R @ self.wrench[3:]])

    def __repr__(self) -> str:
        return (
            f"SynthesisTask({self.name!r}, steps={self.n_steps}, "
            f"samples={self.sample_indices.size}, "
            f"dof>={self.required_dof}, free_axis={self.free_tool_axis}, "
            f"wrench={np.round(self.wrench, 3).tolist()}, scene={self.scene_xml})"
        )


def read_task_toml(path: Path | str) -> dict[str, Any]:
    """Parse and check a ``task.toml`` (see :func:`flexauto.task_toml.read_task_toml`).

    Raises:
        SynthesisError: Missing, not valid TOML, an unknown key, a bad pose or quaternion.
    """
    return _read_task_toml(path, SynthesisError)


def _reproduction_inputs(root: Path, raw: dict[str, Any]) -> tuple[Path, Path, str | None]:
    """The demonstrations folder and ``frames.json`` a scene's task is reproduced from, and
    the scene cache key of that reproduction (None when the inputs cannot be read)."""
    task = raw.get("task", {})
    demos_dir = root / str(task.get("demos", "demos"))
    frames = root / str(task.get("frames", "frames.json"))
    try:  # the same inputs and generator code reproduce the same arrays: reuse them
        key: str | None = scene_cache.scene_key(
            demos_dir,
            frames,
            f"samples=200; duration={task.get('duration')!r}; events={task.get('events')!r}",
        )
    except OSError:
        key = None
    return demos_dir, frames, key


def scene_task_cached(name: str, folder: Path | None = None) -> bool:
    """Whether scene ``name``'s task is ready without learning: it ships its ``traj.npz``, or
    its reproduction is in the scene cache. False for an unknown or unreadable scene too."""
    root = (folder or scenes_dir()) / name
    if (root / "traj.npz").is_file():
        return True
    try:
        raw = read_task_toml(root / "task.toml")
    except (OSError, FlexautoError):
        return False
    key = _reproduction_inputs(root, raw)[2]
    return key is not None and scene_cache.load(key) is not None


def _reproduce_scene(
    name: str, demos_dir: Path, frames: Path, duration: Any, events: tuple[TaskEvent, ...] = ()
) -> scene_cache.Reproduced:
    """Learn the scene's TP-GMM and reproduce its trajectory for ``frames`` (200 samples),
    through the task's ``events``."""
    from flexauto.demos.demoset import DemoSet
    from flexauto.pbd import TaskModel

    try:
        demos = DemoSet.from_folder(demos_dir)
        model = TaskModel.fit(demos)  # `flexauto learn`'s estimator and component count
        traj = model.reproduce(frames, samples=200, duration=duration, events=events)
    except FlexautoError as exc:
        raise SynthesisError(f"scene {name!r}: cannot reproduce its trajectory: {exc}") from exc
    grip = traj.extras.get("grip")
    return scene_cache.Reproduced(
        np.asarray(traj.t, dtype=float), np.asarray(traj.position, dtype=float),
        np.asarray(traj.quaternion, dtype=float),
        None if grip is None else np.asarray(grip, dtype=float), len(demos), model.notes,
    )  # fmt: skip
