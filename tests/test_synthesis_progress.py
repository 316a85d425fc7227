"""The synthesize progress display: rich's live table, and plain lines where stderr is a log."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
from rich.console import Console

from flexauto.cli import main
from flexauto.synthesis.progress import StageProgress


def _console(terminal: bool) -> tuple[Console, io.StringIO]:
    buf = io.StringIO()
    return Console(file=buf, force_terminal=terminal, width=300), buf


def _feed(p: StageProgress) -> None:
    p.update("search", 10, 2)
    p.update("cut rules", 3, 0)
    p.update("cut dof", 4, 0)
    p.update("kinematic+static", 2, 1)
    p.update("settled", 50, 1000)


def test_a_log_gets_plain_lines_with_every_count() -> None:
    con, buf = _console(terminal=False)
    with StageProgress(interval=0.0, console=con) as p:
        _feed(p)
    lines = [ln for ln in buf.getvalue().splitlines() if ln.startswith("synthesize ")]
    assert len(lines) == 5  # one per update with interval 0
    assert lines[-1].endswith(
        "explored 10, complete 2; cuts rules 3, dof 4; kinematic+static 2 -> 1; "
        "settled 50 of 1,000, ETA 00:00"
    )
    assert lines[0].startswith("synthesize 00:00: explored 10, complete 2")


def test_plain_lines_wait_for_their_interval() -> None:
    con, buf = _console(terminal=False)
    with StageProgress(interval=3600.0, console=con) as p:
        _feed(p)
    assert "synthesize 00:00" not in buf.getvalue()  # the first line is due after an hour
    assert "kinematic+static" in buf.getvalue()  # the final table is still drawn


def test_a_terminal_gets_no_plain_lines() -> None:
    con, buf = _console(terminal=True)
    with StageProgress(interval=0.0, console=con) as p:
        _feed(p)
    assert "synthesize 00:00" not in buf.getvalue()


def test_disabled_writes_nothing() -> None:
    con, buf = _console(terminal=False)
    with StageProgress(enabled=False, interval=0.0, console=con) as p:
        _feed(p)
    assert buf.getvalue() == ""


def test_synthesize_into_a_log_prints_progress_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s"
    code = main(["synthesize", "--scene", "door", "--out", str(out), "--workers", "1",
                 "--closed-loop", "0", "--log-every", "0"])  # fmt: skip
    assert code == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("synthesize ")]
    assert lines, err[-2000:]
    assert any("time scaling" in ln and "ETA" in ln for ln in lines)


@pytest.mark.parametrize("bad", ["-1", "nan", "inf"])
def test_log_every_must_be_seconds(
    bad: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["synthesize", "--scene", "door", "--out", str(tmp_path / "s"),
                 "--log-every", bad])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "--log-every = " in err and "out of range; accepted [0, 1e+07]" in err
