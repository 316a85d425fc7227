"""``funnel.png``, drawn here or by a forked child while the command goes on.

Drawing the funnel takes matplotlib: about 0.3 s to import (figure, text and font machinery)
and 0.14 s to draw, at the very end of ``flexauto synthesize``, when the other core is idle.
:class:`FunnelPainter` forks a small child when the command starts (before the heavy
imports, so the fork is cheap); told to :meth:`~FunnelPainter.prepare` -- when the last
candidate is settled, before the closed-loop stage, which runs in the parent -- the child
imports matplotlib on the other core and draws the figure as it will probably be (the funnel
so far, the best assembly tracking in the closed loop); sent the final :class:`FunnelFigure`
it sends that PNG's bytes back at once when the guess was right, or draws it, while the
parent writes the other outputs. The bytes are those
:func:`png` gives in the parent (same function, same library); when the child cannot be
forked or fails, the parent draws the figure itself.
"""

from __future__ import annotations

import contextlib
import io
import math
import multiprocessing
import os
import sys
from collections.abc import Sequence
from multiprocessing.connection import Connection
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from flexauto.synthesis.result import FunnelRow
    from flexauto.synthesis.search import SearchStats

__all__ = ["FunnelFigure", "FunnelPainter", "png"]

_PREPARE = "prepare"


class FunnelFigure(NamedTuple):
    """What ``funnel.png`` shows.

    Attributes:
        labels: ``orderings`` and the stages, top to bottom.
        left: Candidates left after each (the first: all orderings).
        title: The title line (tree nodes explored, cuts).
    """

    labels: tuple[str, ...]
    left: tuple[int, ...]
    title: str

    @classmethod
    def of(cls, rows: Sequence[FunnelRow], search: SearchStats) -> FunnelFigure:
        """The figure of the funnel ``rows`` and the tree search's counts."""
        cuts = ", ".join(f"{k} {v:,}" for k, v in search.cuts.items() if v)
        return cls(
            labels=("orderings", *(f.stage for f in rows)),
            left=(rows[0].entered, *(f.survived for f in rows)),
            title=f"funnel: {search.explored:,} tree nodes explored; cuts: {cuts or 'none'}",
        )


def _count_label(v: float, _pos: object = None) -> str:
    """A log-axis tick label in plain text: ``1``, ``1,000``, ``1e6``."""
    return f"{v:,.0f}" if 1 <= v < 1e4 else f"1e{round(math.log10(v))}" if v > 0 else f"{v:g}"


def png(figure: FunnelFigure) -> bytes:
    """The funnel as PNG bytes: candidates left after each stage (log scale)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, NullLocator

    labels, left = figure.labels, figure.left
    fig = Figure(figsize=(7.5, 0.45 * len(labels) + 1.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    y = list(range(len(labels)))[::-1]
    ax.barh(y, [max(n, 0.8) for n in left], color="#4c72b0", log=True)
    for yi, n in zip(y, left, strict=True):
        ax.text(max(n, 1), yi, f" {n:,}", va="center", fontsize=8)
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("candidates left (log scale)")
    ax.set_title(figure.title, fontsize=9)
    ax.set_xlim(0.5, max([*left, 1]) * 30)
    # plain-text tick labels: the default log labels are mathtext, whose parser costs ~1 s;
    # no minor ticks
    ax.xaxis.set_major_formatter(FuncFormatter(_count_label))
    ax.xaxis.set_minor_locator(NullLocator())  # ~10 tick artists per decade otherwise
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


def _prepare() -> None:
    """Import what :func:`png` needs."""
    import matplotlib.backends.backend_agg
    import matplotlib.figure
    import matplotlib.ticker  # noqa: F401


class FunnelPainter:
    """A forked child that draws ``funnel.png`` (see the module); use it as a context manager,
    which ends the child.

    Args:
        fork: Fork the child (False, or no ``fork`` start method: the parent draws).
    """

    def __init__(self, fork: bool = True) -> None:
        self._conn: Connection | None = None
        self._child: Any = None
        self._asked: FunnelFigure | None = None
        self._prepared = False
        if not fork or "fork" not in multiprocessing.get_all_start_methods():
            return
        ours, theirs = multiprocessing.get_context("fork").Pipe()
        try:
            child = multiprocessing.get_context("fork").Process(
                target=_serve, args=(theirs, ours), name="flexauto-funnel", daemon=True
            )
            child.start()
        except OSError:
            ours.close()
            return
        finally:
            theirs.close()
        self._conn, self._child = ours, child

    def prepare(self, guess: FunnelFigure | None = None) -> None:
        """Let the child import matplotlib now and draw ``guess``, the figure as it will
        probably be (once; later calls do nothing): asked that same figure, the child
        answers at once."""
        if not self._prepared:
            self._prepared = True
            self._send((_PREPARE, guess))

    def ask(self, figure: FunnelFigure) -> None:
        """Have the child draw ``figure``; :meth:`result` gives the PNG."""
        self._asked = figure
        self._send(figure)

    def result(self) -> bytes:
        """The PNG of the figure :meth:`ask` was given (drawn here if the child failed)."""
        assert self._asked is not None, "ask first"
        data = None
        if self._conn is not None:
            try:
                data = self._conn.recv()
            except (EOFError, OSError):
                data = None
            self.close()
        return data if isinstance(data, bytes) else png(self._asked)

    def _send(self, message: object) -> None:
        if self._conn is None:
            return
        try:
            self._conn.send(message)
        except OSError:  # the child is gone: draw here
            self.close()

    def close(self) -> None:
        """End the child (told to stop unless it was asked a figure already)."""
        conn, child, self._conn, self._child = self._conn, self._child, None, None
        if conn is not None:
            if self._asked is None:
                with contextlib.suppress(OSError):  # the child is gone already
                    conn.send(None)
            conn.close()
        if child is not None:
            child.join(timeout=5.0)
            if child.is_alive():  # pragma: no cover (a hung child)
                child.kill()
                child.join()

    def __enter__(self) -> FunnelPainter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.close()


def _serve(conn: Connection, parents: Connection) -> None:
    """In the child: import matplotlib when told, draw what is asked and send the PNG's bytes
    (an error is sent as a string: the parent then draws); ``None`` or a closed pipe: stop."""
    parents.close()  # the parent's end: EOF here once the parent closes its end or exits
    sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (the child exits next)
    drawn: tuple[FunnelFigure, bytes] | None = None  # the guess and its PNG
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if isinstance(message, tuple) and message[:1] == (_PREPARE,):
            _prepare()
            guess = message[1]
            with contextlib.suppress(Exception):  # a bad guess is drawn again when asked
                drawn = None if guess is None else (guess, png(guess))
            continue
        if not isinstance(message, FunnelFigure):  # None: stop
            return
        try:
            conn.send(drawn[1] if drawn is not None and drawn[0] == message else png(message))
        except Exception as exc:  # the parent draws it then
            conn.send(f"{type(exc).__name__}: {exc}")
        return
