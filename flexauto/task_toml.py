"""The one reader of a scene's ``task.toml`` (schema of DESIGN.md).

Both users of the file -- the synthesis task (:mod:`flexauto.synthesis.task`) and the twin's
scene setup (:mod:`flexauto.backends.scene`) -- read it here, so a typo such as
``required_dofs`` or ``[robott]`` is an error naming the key and the accepted ones (as in
``can.toml``), the poses in it are finite with unit quaternions, and the files it names (the
scene MJCF, demonstrations, frames) stay inside its folder unless given as absolute paths, and
what the scene MJCF includes or loads stays inside the scene's folder.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from flexauto.errors import FlexautoError, SceneError
from flexauto.files import (
    check_keys,
    float_array,
    read_json,
    read_text,
    read_toml,
    table,
    unit_quaternions,
)

__all__ = ["TASK_KEYS", "check_scene_xml", "check_task_values", "read_task_toml"]

TOP_KEYS = ("task", "robot", "scene", "frames")
TASK_KEYS = ("name", "tool", "required_dof", "free_tool_axis_rotation", "wrench",
             "wrench_while", "samples", "duration", "demos", "frames", "ground_truth", "object",
             "object_mass", "events")  # fmt: skip
EVENT_KEYS = ("name", "frame", "grip", "tcp_position", "tcp_quaternion")
ROBOT_KEYS = ("base_position", "base_quaternion")
SCENE_KEYS = ("mjcf", "collision_bodies")
POSE_KEYS = ("position", "quaternion")


def _pose(raw: dict[str, Any], pos: str, quat: str, where: str, error: type[FlexautoError]) -> None:
    if pos in raw:
        float_array(raw[pos], f"{where}: {pos}", error, shape=(3,), max_abs=1e6)
    if quat in raw:
        q = float_array(raw[quat], f"{where}: {quat}", error, shape=(4,), max_abs=1e6)
        unit_quaternions(q, f"{where}: {quat}", error)


def _inside(
    folder: Path, value: object, where: str, error: type[FlexautoError], *, absolute: bool = False
) -> Path:
    """``folder / value``, refused if a relative ``value`` climbs out of ``folder`` (``..`` or a
    link). An absolute path is the author's explicit choice: accepted where ``absolute``."""
    if not isinstance(value, str) or not value:
        raise error(f"{where} = {value!r}: expected a file name relative to {folder}")
    if Path(value).is_absolute():
        if absolute:
            return Path(value)
        raise error(
            f"{where} = {value!r}: leaves the scene folder {folder}; paths must stay inside it"
        )
    target = folder / value
    if not target.resolve().is_relative_to(folder.resolve()):
        raise error(
            f"{where} = {value!r}: leaves the scene folder {folder}; paths must stay inside it"
        )
    return target


def check_scene_xml(path: Path, error: type[FlexautoError]) -> None:
    """Refuse a scene MJCF whose ``<include>`` or asset ``file`` reads outside its folder.

    Raises:
        error: Not UTF-8, not XML, a DOCTYPE/ENTITY, or a file path leaving the folder.
    """
    text = read_text(path, error)
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise error(f"{path}: DOCTYPE/ENTITY declarations are not accepted in MJCF")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise error(f"{path}: not valid XML: {exc}") from None
    folder = path.parent
    dirs = {"mesh": "", "texture": "", "hfield": "", "skin": ""}
    for comp in root.iter("compiler"):
        asset = comp.get("assetdir", "")
        dirs = {"mesh": comp.get("meshdir", asset), "texture": comp.get("texturedir", asset),
                "hfield": asset, "skin": asset}  # fmt: skip
        for d in {asset, *dirs.values()} - {""}:
            _inside(folder, d, f"{path}: <compiler> directory", error)
    for el in root.iter():
        file = el.get("file")
        if file is not None:
            base = dirs.get(el.tag, "")
            _inside(folder, str(Path(base) / file) if base else file, f"{path}: <{el.tag}> file",
                    error)  # fmt: skip


def read_task_toml(path: Path | str, error: type[FlexautoError] = SceneError) -> dict[str, Any]:
    """Parse and check a ``task.toml``.

    Returns:
        The parsed tables (``task``, ``robot``, ``scene``, ``frames``), as written.

    Raises:
        error: Missing, not UTF-8, not TOML, an unknown table or key (naming it and the
            accepted ones), a table that is not a table, a pose that is not finite, a zero
            or non-unit quaternion, a non-numeric duration.
    """
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: task configuration not found")
    raw = read_toml(path, error)
    src = str(path)
    check_keys(raw, TOP_KEYS, src, error)
    if "task" not in raw:  # an empty (or cut) file ran on every default, exit 0
        raise error(
            f"{src}: no [task] table; a task file has [task] (name, tool, required_dof, ...) "
            f"and optionally [robot], [scene], [frames]"
        )
    task = table(raw.get("task", {}), f"{src}: [task]", error)
    check_keys(task, TASK_KEYS, f"{src}: [task]", error)
    events = task.get("events", [])
    if not isinstance(events, list):
        raise error(f"{src}: task.events = {events!r}: expected [[task.events]] tables")
    for i, ev in enumerate(events):
        where = f"{src}: task.events[{i}]"
        check_keys(table(ev, where, error), EVENT_KEYS, where, error)
        _pose(ev, "tcp_position", "tcp_quaternion", where, error)
    if "duration" in task:
        d = task["duration"]
        if isinstance(d, bool) or not isinstance(d, int | float) or not 0 < d <= 1e5:
            raise error(f"{src}: task.duration = {d!r}: expected seconds in (0, 1e5]")
    check_task_values(task, src, error)
    robot = table(raw.get("robot", {}), f"{src}: [robot]", error)
    check_keys(robot, ROBOT_KEYS, f"{src}: [robot]", error)
    _pose(robot, "base_position", "base_quaternion", f"{src}: robot", error)
    scene = table(raw.get("scene", {}), f"{src}: [scene]", error)
    check_keys(scene, SCENE_KEYS, f"{src}: [scene]", error)
    folder = path.parent
    paths = {
        key: _inside(folder, task[key], f"{src}: task.{key}", error, absolute=True)
        for key in ("demos", "frames", "ground_truth")
        if key in task
    }
    if "mjcf" in scene:
        xml = _inside(folder, scene["mjcf"], f"{src}: scene.mjcf", error, absolute=True)
        if xml.is_file():
            check_scene_xml(xml, error)
    frames = table(raw.get("frames", {}), f"{src}: [frames]", error)
    for name, spec in frames.items():
        where = f"{src}: frames.{name}"
        check_keys(table(spec, where, error), POSE_KEYS, where, error)
        _pose(spec, "position", "quaternion", where, error)
    _check_events(events, set(frames) | _frame_names(paths.get("frames"), error), src, error)
    return raw


def _integer(task: dict[str, Any], key: str, low: int, high: int | None) -> bool:
    v = task[key]
    return isinstance(v, int) and not isinstance(v, bool) and low <= v <= (high or v)


def check_task_values(task: dict[str, Any], src: str, error: type[FlexautoError]) -> None:
    """The ``[task]`` values every command reads have their type and range, so ``run`` and
    ``describe`` refuse what ``synthesize`` and ``check`` refuse (one reader for all).

    Raises:
        error: A name, tool or object that is not a string, ``required_dof`` not an integer
            1..6, ``samples`` not an integer >= 2, ``free_tool_axis_rotation`` not a boolean,
            ``wrench`` not 6 finite numbers, ``wrench_while`` other than ``'grip'``,
            ``object_mass`` not a finite number >= 0.
    """
    for key in ("name", "tool", "object"):
        if key in task and (not isinstance(task[key], str) or not task[key]):
            raise error(f"{src}: task.{key} = {task[key]!r}: expected a non-empty string")
    if "required_dof" in task and not _integer(task, "required_dof", 1, 6):
        raise error(f"{src}: task.required_dof = {task['required_dof']!r} must be an integer 1..6")
    if "samples" in task and not _integer(task, "samples", 2, None):
        raise error(f"{src}: task.samples = {task['samples']!r} must be an integer >= 2")
    free = task.get("free_tool_axis_rotation", False)
    if not isinstance(free, bool):
        raise error(f"{src}: task.free_tool_axis_rotation = {free!r}: expected true or false")
    if "wrench" in task:
        float_array(task["wrench"], f"{src}: task.wrench [N, N m]", error, shape=(6,),
                    max_abs=1e6)  # fmt: skip
    if task.get("wrench_while", "grip") != "grip":
        raise error(f"{src}: task.wrench_while = {task['wrench_while']!r}; only 'grip'")
    mass = task.get("object_mass", 0.0)
    if isinstance(mass, bool) or not isinstance(mass, int | float) or not 0 <= mass < 1e6:
        raise error(f"{src}: task.object_mass = {mass!r}: expected kilograms >= 0")


def _frame_names(path: Path | None, error: type[FlexautoError]) -> set[str]:
    """The frame names of the ``task.frames`` file (none without one)."""
    if path is None or not path.is_file():
        return set()
    doc = read_json(path, error)
    named = doc.get("frames", {}) if isinstance(doc, dict) else {}
    return set(named) if isinstance(named, dict) else set()


def _check_events(events: list[Any], known: set[str], src: str, error: type[FlexautoError]) -> None:
    """Each ``[[task.events]]`` names a known frame and a ``grip`` of ``rise`` or ``fall``.

    Raises:
        error: An event names a frame neither ``[frames]`` nor the frames file defines, or
            another ``grip``.
    """
    for i, ev in enumerate(events):
        where = f"{src}: task.events[{i}]"
        frame = ev.get("frame")
        if frame is not None and not isinstance(frame, str):
            raise error(f"{where}: frame = {frame!r}: expected a task frame's name (a string)")
        if frame is not None and known and frame not in known:
            raise error(f"{where}: frame = {frame!r} is not a task frame; known: {sorted(known)}")
        grip = ev.get("grip")
        if grip is not None and grip not in ("rise", "fall"):
            raise error(f"{where}: grip = {grip!r}; expected 'rise' or 'fall'")
