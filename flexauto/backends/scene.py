"""Scenes for the twin: ``scenes/<name>/`` with ``scene.xml`` and ``task.toml``.

A scene is moved to a new task situation by its frames: a body named like a frame (the
``door``), or the body holding a site of that name (the ``pick`` / ``place`` pads), is put
at the frame's pose; the task's ``object`` follows the ``pick`` frame rigidly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from flexauto.assembly.assembly import Assembly
from flexauto.assembly.mjcf import assembly_spec, compile_spec, place_in_scene
from flexauto.errors import BackendError, FlexautoError, ModelError
from flexauto.geometry import SE3
from flexauto.paths import data_dir
from flexauto.task_toml import check_scene_xml, read_task_toml

__all__ = [
    "SCENES_ROOT", "SceneSetup", "build_world", "check_object_mass", "find_scene", "scene_mjcf",
    "world_name", "world_spec",
]  # fmt: skip

SCENES_ROOT = data_dir("scenes")


def find_scene(name: str | Path) -> Path:
    """The folder of scene ``name`` (a shipped scene name or a folder path).

    Raises:
        BackendError: No such scene.
    """
    path = Path(name)
    for candidate in (path, SCENES_ROOT / str(name)):
        if (candidate / "scene.xml").is_file() or (candidate / "task.toml").is_file():
            return candidate
    shipped = sorted(p.name for p in SCENES_ROOT.glob("*") if (p / "scene.xml").is_file())
    raise BackendError(
        f"unknown scene {str(name)!r}; shipped scenes: {shipped} (or a folder with scene.xml "
        "or task.toml)"
    )


def scene_mjcf(folder: Path, raw: dict[str, Any]) -> Path | None:
    """The scene MJCF of a scene folder, as synthesis reads it: its ``task.toml``'s
    ``scene.mjcf`` (relative to the folder), else ``scene.xml`` where there is one, else None
    (the robot alone)."""
    mjcf = raw.get("scene", {}).get("mjcf")
    if mjcf is not None:
        return folder / str(mjcf)
    return folder / "scene.xml" if (folder / "scene.xml").is_file() else None


def check_object_mass(
    xml: Path, raw: dict[str, Any], where: Path | str, error: type[FlexautoError]
) -> None:
    """``task.object_mass`` is the mass the scene MJCF gives the task's ``object`` body (and
    what it carries), the mass the twin simulates; neither is read from the other.

    Raises:
        error: The two differ (by more than 1e-6 relative), or the object is no body of the
            scene, naming both.
    """
    task = raw.get("task", {})
    if "object_mass" not in task or "object" not in task:
        return
    try:
        model = mujoco.MjModel.from_xml_path(str(xml))
    except ValueError:  # the scene's own errors are reported where it is built
        return
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, str(task["object"]))
    if body < 0:
        raise error(f"{where}: task.object = {task['object']!r} is no body of {xml}")
    mass, want = float(model.body_subtreemass[body]), float(task["object_mass"])
    if abs(mass - want) > 1e-6 * max(mass, want, 1e-3):
        raise error(
            f"{where}: task.object_mass = {want:g} kg, but {xml.name} gives the object "
            f"{task['object']!r} {mass:g} kg (the mass the twin simulates); make them agree"
        )


def _pose(table: dict[str, Any], pos: str, quat: str) -> SE3:
    return SE3.from_pos_quat(table.get(pos, [0.0, 0.0, 0.0]), table.get(quat, [1.0, 0.0, 0.0, 0.0]))


@dataclass(frozen=True, eq=False)
class SceneSetup:
    """A scene folder's task settings.

    Attributes:
        folder: The scene folder (None: the robot alone).
        name: Task name.
        tool: Tool module the task needs (``pen``, ``gripper``).
        base_pose: Robot base pose in the world.
        wrench: Wrench the tool exerts, tcp axes ``[N, N m]``.  # (6,)
        object_name: Body of the manipulated object ("" if none).
        frames: Task frames of the shipped situation.
        raw: The parsed ``task.toml``.
    """

    folder: Path | None
    name: str = "none"
    tool: str = ""
    base_pose: SE3 = field(default_factory=SE3.identity)
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))
    object_name: str = ""
    frames: dict[str, SE3] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def load(cls, name: str | Path | None) -> SceneSetup:
        """Read ``scene.xml`` + ``task.toml`` of scene ``name`` (None: no scene)."""
        if name is None:
            return cls(None)
        folder = find_scene(name)
        toml_path = folder / "task.toml"
        raw: dict[str, Any] = {}
        if toml_path.is_file():
            raw = read_task_toml(toml_path, BackendError)
        xml = scene_mjcf(folder, raw)
        if xml is not None and not xml.is_file():
            raise BackendError(f"{toml_path}: scene.mjcf = {str(xml.name)!r}: no file {xml}")
        if xml is not None:
            check_scene_xml(xml, BackendError)  # includes/assets stay inside
            check_object_mass(xml, raw, toml_path, BackendError)
        task, robot = raw.get("task", {}), raw.get("robot", {})
        wrench = np.array(task.get("wrench", [0.0] * 6), dtype=float)
        if wrench.shape != (6,):
            raise BackendError(
                f"{toml_path}: [task] wrench must have 6 entries, got {wrench.shape}"
            )
        frames = {n: _pose(f, "position", "quaternion") for n, f in raw.get("frames", {}).items()}
        return cls(
            folder,
            str(task.get("name", folder.name)),
            str(task.get("tool", "")),
            _pose(robot, "base_position", "base_quaternion"),
            wrench,
            str(task.get("object", "")),
            frames,
            raw,
        )

    @property
    def xml(self) -> Path | None:
        """The scene MJCF."""
        return None if self.folder is None else scene_mjcf(self.folder, self.raw)

    def __repr__(self) -> str:
        return f"SceneSetup({self.name!r}, tool={self.tool!r}, frames={list(self.frames)})"


def build_world(
    assembly: Assembly,
    scene: SceneSetup,
    frames: dict[str, SE3] | None = None,
    visual: bool = True,
) -> mujoco.MjModel:
    """Compile the robot placed in ``scene``, moved to ``frames`` (default: the scene's).

    Frame poses replace top-level body poses (world axes); the object follows ``pick``.
    ``visual=False``: without the modules' visual geoms, which take no part in the physics
    (the bodies' inertias are explicit): the same states step for step, cheaper steps (the
    headless twin's plant).

    Raises:
        BackendError: A frame matches no body or site of the scene.
    """
    spec = world_spec(assembly, scene, frames, visual=visual)
    return compile_spec(spec, world_name(assembly, scene))


def world_spec(
    assembly: Assembly,
    scene: SceneSetup,
    frames: dict[str, SE3] | None = None,
    visual: bool = True,
) -> mujoco.MjSpec:
    """The spec :func:`build_world` compiles; ``visual=False``: without the modules' visual
    geoms (for ``CollisionRules.compile``).

    Raises:
        BackendError: A frame matches no body or site of the scene.
    """
    if scene.xml is None:
        return assembly_spec(assembly, scene.base_pose, visual=visual)
    try:
        return place_in_scene(
            assembly, scene.xml, scene.base_pose, frames, scene.object_name, visual=visual
        )
    except ModelError as exc:
        raise BackendError(str(exc)) from None


def world_name(assembly: Assembly, scene: SceneSetup) -> str:
    """How compiler errors name the world of ``assembly`` in ``scene``."""
    if scene.xml is None:
        return f"assembly {assembly.sequence!r}"
    return f"assembly {assembly.sequence!r} in scene {scene.name!r}"
