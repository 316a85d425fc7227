"""task.toml reading (flexauto/task_toml.py): a file without its [task] table."""

from __future__ import annotations

from pathlib import Path

import pytest

from flexauto.errors import SceneError, SynthesisError
from flexauto.task_toml import read_task_toml


@pytest.mark.parametrize("text", ["", "# only a comment\n", "[robot]\nbase_position = [0, 0, 0]\n"])
def test_a_file_without_task_is_refused(tmp_path: Path, text: str) -> None:
    """An empty task.toml was read as every default: 'check --task-config empty.toml' exit 0."""
    path = tmp_path / "task.toml"
    path.write_text(text)
    for error in (SceneError, SynthesisError):
        with pytest.raises(error, match=rf"^{path}: no \[task\] table; a task file has \[task\]"):
            read_task_toml(path, error)
    path.write_text(text + '[task]\ntool = "pen"\n')
    assert read_task_toml(path)["task"] == {"tool": "pen"}
