"""The one reader of a scene's ``task.toml`` (schema of DESIGN.md).

Both users of the file -- the synthesis task (:mod:`flexauto.synthesis.task`) and the twin's
scene setup (:mod:`flexauto.backends.scene`) -- read it here, so a typo such as
``required_dofs`` or ``[robott]`` is an error naming the key and the accepted ones (as in
``can.toml``), and the poses in it are finite with unit quaternions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from flexauto.errors import FlexautoError, SceneError
from flexauto.files import check_keys, float_array, read_toml, table, unit_quaternions

__all__ = ["TASK_KEYS", "read_task_toml"]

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
        q = float_array(raw[quat], f"{where}: {quat}", error, shape=(4,))
        unit_quaternions(q, f"{where}: {quat}", error)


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
    robot = table(raw.get("robot", {}), f"{src}: [robot]", error)
    check_keys(robot, ROBOT_KEYS, f"{src}: [robot]", error)
    _pose(robot, "base_position", "base_quaternion", f"{src}: robot", error)
    scene = table(raw.get("scene", {}), f"{src}: [scene]", error)
    check_keys(scene, SCENE_KEYS, f"{src}: [scene]", error)
    frames = table(raw.get("frames", {}), f"{src}: [frames]", error)
    for name, spec in frames.items():
        where = f"{src}: frames.{name}"
        check_keys(table(spec, where, error), POSE_KEYS, where, error)
        _pose(spec, "position", "quaternion", where, error)
    return raw
