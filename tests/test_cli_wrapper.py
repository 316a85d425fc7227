"""The CLI wrapper: usage errors are one line, a closed stdout is quiet, a bug is one line."""

from __future__ import annotations

import argparse
import io
import subprocess
import sys

import pytest

from flexauto.cli import EXIT_BAD_INPUT, EXIT_BUG, main


def _one_error_line(err: str, command: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"flexauto {command}: error:"), err
    return lines[0]


@pytest.mark.parametrize(
    ("argv", "command", "needle"),
    [
        (["learn", "x", "--components", "abc"], "learn", "'abc'"),
        (["synthesize", "--scene", "door", "--out", "o", "--objective", "foo"], "synthesize",
         "'foo'"),
        (["reproduce", "m.npz"], "reproduce", "--frames"),
        (["assemblies", "--count", "--nonsense"], "assemblies", "--nonsense"),
        (["no-such-command"], "", "no-such-command"),
    ],
)  # fmt: skip
def test_usage_errors_are_one_line(
    argv: list[str], command: str, needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == EXIT_BAD_INPUT
    cap = capsys.readouterr()
    lines = cap.err.splitlines()
    assert len(lines) == 1 and needle in lines[0] and "usage:" not in cap.err, cap.err
    assert lines[0].startswith(f"flexauto {command}".strip()), lines[0]


def test_help_exits_zero(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["learn", "--help"]) == 0
    assert "demos_dir" in capsys.readouterr().out
    assert main(["--help"]) == 0
    assert "--debug" in capsys.readouterr().out


def _fake_command(monkeypatch: pytest.MonkeyPatch, exc: BaseException) -> None:
    """Make ``flexauto assemblies`` raise ``exc``."""

    def boom(_args: argparse.Namespace) -> int:
        raise exc

    import flexauto.cli.modules_cmds as mc

    monkeypatch.setattr(mc, "_assemblies", boom)


def test_unexpected_exception_is_one_line_exit_1(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _fake_command(monkeypatch, ZeroDivisionError("division by zero"))
    assert main(["assemblies", "--count"]) == EXIT_BUG
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("flexauto assemblies: internal error (ZeroDivisionError")
    assert "bug" in lines[0] and "--debug" in lines[0]


def test_debug_prints_the_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _fake_command(monkeypatch, ZeroDivisionError("division by zero"))
    assert main(["assemblies", "--count", "--debug"]) == EXIT_BUG
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError" in err
    assert err.splitlines()[-1].startswith("flexauto assemblies: internal error")


def test_multiline_flexauto_error_is_folded(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from flexauto.errors import ModuleError

    _fake_command(monkeypatch, ModuleError("first line\nsecond line"))
    assert main(["assemblies"]) == EXIT_BAD_INPUT
    line = _one_error_line(capsys.readouterr().err, "assemblies")
    assert "first line second line" in line


class _ClosedPipe(io.StringIO):
    def write(self, s: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


def test_closed_stdout_ends_quietly(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["assemblies", "--modules", "lwa4p_paper", "--json"]) == 0
    assert capsys.readouterr().err == ""


def test_closed_pipe_console_script() -> None:
    """``flexauto assemblies --json | head -c 400`` (the issue's case), as a real pipe."""
    code = (
        "import sys, os; r, w = os.pipe(); os.close(r); os.dup2(w, 1); "
        "from flexauto.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, "assemblies", "--modules", "lwa4p_paper", "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.stderr == "" and proc.returncode == 0, proc.stderr
