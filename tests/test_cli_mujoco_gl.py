"""The command line imports MuJoCo without its OpenGL (glfw) loader: no command renders."""

from __future__ import annotations

import os
import subprocess
import sys


def test_the_command_line_imports_mujoco_without_its_gl_unless_asked() -> None:
    code = (
        "import os, sys\n"
        "from flexauto.cli import main\n"
        "main(['synthesize', '--help'])\n"
        "import mujoco\n"
        "print(os.environ['MUJOCO_GL'], 'glfw' in sys.modules)\n"
    )
    for env, expect in (({}, "disable False"), ({"MUJOCO_GL": "glfw"}, "glfw True")):
        run = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
            env={k: v for k, v in os.environ.items() if k != "MUJOCO_GL"} | env,
        )  # fmt: skip
        assert run.returncode == 0, run.stderr[-2000:]
        assert run.stdout.strip().splitlines()[-1] == expect
