"""funnel.png drawn by a forked child (flexauto/synthesis/funnel_png.py) and toppra imported
without matplotlib (flexauto/_toppra.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from flexauto.synthesis.funnel_png import FunnelFigure, FunnelPainter, png

FIGURE = FunnelFigure(
    labels=("orderings", "rules", "dof", "kinematic+static", "closed loop"),
    left=(9_864_100, 83, 76, 5, 0),
    title="funnel: 160 tree nodes explored; cuts: rules 6, dof 7",
)


def _is_png(data: bytes) -> bool:
    return data[:8] == b"\x89PNG\r\n\x1a\n"


def test_png_draws_the_figure() -> None:
    a, b = png(FIGURE), png(FIGURE._replace(left=(9_864_100, 83, 76, 5, 1)))
    assert _is_png(a) and _is_png(b) and a != b


@pytest.mark.parametrize("prepare", [True, False])
def test_child_gives_the_parents_bytes(prepare: bool) -> None:
    with FunnelPainter() as painter:
        assert painter._child is not None and painter._child.is_alive()
        if prepare:
            painter.prepare()
            painter.prepare()  # once only: a second call sends nothing
        painter.ask(FIGURE)
        data = painter.result()
        assert painter._child is None  # ended once it answered
    assert data == png(FIGURE)


@pytest.mark.parametrize("right", [True, False])
def test_the_guess_drawn_ahead_is_sent_only_when_right(right: bool) -> None:
    final = FIGURE if right else FIGURE._replace(left=(9_864_100, 83, 76, 5, 4))
    with FunnelPainter() as painter:
        painter.prepare(FIGURE)
        painter.ask(final)
        assert painter.result() == png(final)


def test_a_guess_that_cannot_be_drawn_is_left_alone() -> None:
    bad = FunnelFigure(labels=("orderings", "rules"), left=(10,), title="mismatched rows")
    with FunnelPainter() as painter:
        painter.prepare(bad)
        painter.ask(FIGURE)
        assert painter.result() == png(FIGURE)


def test_without_a_child_the_parent_draws() -> None:
    with FunnelPainter(fork=False) as painter:
        assert painter._child is None
        painter.prepare()
        painter.ask(FIGURE)
        assert painter.result() == png(FIGURE)


def test_a_dead_child_leaves_the_drawing_to_the_parent() -> None:
    painter = FunnelPainter()
    painter._child.kill()
    painter._child.join()
    painter.prepare()  # the pipe may or may not report the dead child yet
    painter.ask(FIGURE)
    assert painter.result() == png(FIGURE)
    assert painter._child is None


def test_a_child_that_fails_to_draw_leaves_it_to_the_parent() -> None:
    bad = FunnelFigure(labels=("orderings", "rules"), left=(10,), title="mismatched rows")
    with FunnelPainter() as painter:
        painter.ask(bad)
        with pytest.raises(ValueError, match="zip"):  # the child's error, drawn here again
            painter.result()


def test_an_unused_child_ends_on_close() -> None:
    painter = FunnelPainter()
    child = painter._child
    painter.close()
    assert not child.is_alive() and child.exitcode == 0


def test_toppra_loads_without_matplotlib_whose_pyplot_it_gets_on_use() -> None:
    code = (
        "import sys\n"
        "import flexauto.synthesis.timing\n"
        "import toppra.algorithm.algorithm as a, toppra.parametrizer as p\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported'\n"
        "assert a.plt is p.plt\n"
        "plot = a.plt.plot\n"  # the stand-in imports the real pyplot
        "import matplotlib.pyplot as real\n"
        "assert plot is real.plot and sys.modules['matplotlib.pyplot'] is real\n"
        "print('ok')\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]
