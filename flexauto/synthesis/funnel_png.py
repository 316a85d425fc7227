"""``funnel.png``: candidates left after each stage, as horizontal bars on a log axis.

Drawn with Pillow's ``ImageDraw`` (antialiased DejaVu Sans, the font matplotlib ships and
uses by default): about 0.03 s with the import. matplotlib drew the same chart in about
0.45 s of CPU (0.3 s to import its figure, text and font machinery, 0.14 s to draw), a
sixth of a warm ``flexauto synthesize`` door run for one small picture.

The picture: a title (tree nodes explored, cuts), one bar per row (``orderings``, then the
stages) whose length is the count on a log axis from 0.5 to 30 times the largest count,
the count beside each bar (with how many a stage ran and why not the others, where it ran
only some), decade ticks with plain-text labels (``1``, ``1,000``, ``1e6``)
and the axis label. 90 dpi, 7.5 in wide, 0.45 in per row plus 1.2 in.
"""

from __future__ import annotations

import functools
import io
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from flexauto.errors import SynthesisError

if TYPE_CHECKING:
    from flexauto.synthesis.result import FunnelRow
    from flexauto.synthesis.search import SearchStats

__all__ = ["FunnelFigure", "png"]

_DPI = 90
_BAR = (0x4C, 0x72, 0xB0)  # matplotlib's "#4c72b0"
_INK = (0, 0, 0)
_PAPER = (255, 255, 255)


class FunnelFigure(NamedTuple):
    """What ``funnel.png`` shows.

    Attributes:
        labels: ``orderings`` and the stages, top to bottom.
        left: Candidates left after each (the first: all orderings; a stage that ran only
            some of those that reached it: its survivors).
        title: The title line (tree nodes explored, cuts).
        remarks: Text after each count ("" for none; one per label, or none at all): how
            many a stage ran and why it did not run the others.
    """

    labels: tuple[str, ...]
    left: tuple[int, ...]
    title: str
    remarks: tuple[str, ...] = ()

    @classmethod
    def of(cls, rows: Sequence[FunnelRow], search: SearchStats) -> FunnelFigure:
        """The figure of the funnel ``rows`` and the tree search's counts."""
        cuts = ", ".join(f"{k} {v:,}" for k, v in search.cuts.items() if v)
        remarks = tuple(
            f" (ran {f.entered:,}; {f.not_run:,} not run: {f.not_run_reason})" if f.not_run
            else "" for f in rows
        )  # fmt: skip
        return cls(
            labels=("orderings", *(f.stage for f in rows)),
            left=(rows[0].entered, *(f.survived for f in rows)),
            title=f"funnel: {search.explored:,} tree nodes explored; cuts: {cuts or 'none'}",
            remarks=("", *remarks) if any(remarks) else (),
        )


def count_label(v: float) -> str:
    """A log-axis tick label in plain text: ``1``, ``1,000``, ``1e6``."""
    return f"{v:,.0f}" if 1 <= v < 1e4 else f"1e{round(math.log10(v))}" if v > 0 else f"{v:g}"


@functools.lru_cache(maxsize=8)
def _font(points: float) -> Any:
    """DejaVu Sans at ``points`` [pt] (90 dpi): matplotlib's copy when installed, else
    Pillow's own scalable default font."""
    from PIL import ImageFont

    px = round(points * _DPI / 72)
    for folder in sys.path:  # matplotlib's package data, without importing matplotlib
        ttf = Path(folder or ".") / "matplotlib" / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf"
        if ttf.is_file():
            return ImageFont.truetype(str(ttf), px)
    return ImageFont.load_default(size=px)


def png(figure: FunnelFigure) -> bytes:
    """The funnel as PNG bytes (see the module)."""
    from PIL import Image, ImageDraw

    labels, left = figure.labels, figure.left
    if len(labels) != len(left):
        raise SynthesisError(
            f"funnel figure: {len(labels)} labels {list(labels)} but {len(left)} counts "
            f"{list(left)} (funnel_png.png); accepted: one count per label"
        )
    remarks = figure.remarks or ("",) * len(labels)
    if len(remarks) != len(labels):
        raise SynthesisError(
            f"funnel figure: {len(labels)} labels {list(labels)} but {len(remarks)} remarks "
            f"{list(remarks)} (funnel_png.png); accepted: one remark per label, or none"
        )
    width, height = round(7.5 * _DPI), round((0.45 * len(labels) + 1.2) * _DPI)
    image = Image.new("RGB", (width, height), _PAPER)
    draw = ImageDraw.Draw(image)
    small, tick, title_font = _font(8), _font(10), _font(9)
    lo, hi = 0.5, max([*left, 1]) * 30.0
    # the axes box: labels on the left, title on top, ticks and axis label below
    x0 = 12 + max(draw.textlength(s, font=small) for s in labels) + 6
    x1, y0, y1 = width - 14, 30, height - 52
    span = math.log10(hi) - math.log10(lo)

    def x_of(v: float) -> float:
        return x0 + (x1 - x0) * (math.log10(max(v, lo)) - math.log10(lo)) / span

    draw.text(((x0 + x1) / 2, y0 - 8), figure.title, fill=_INK, font=title_font, anchor="md")
    row = (y1 - y0) / len(labels)
    for i, (name, n, remark) in enumerate(zip(labels, left, remarks, strict=True)):
        yc = y0 + row * (i + 0.5)
        draw.rectangle(
            [x0, yc - 0.4 * row, x_of(max(n, 0.8)), yc + 0.4 * row], fill=_BAR
        )  # fmt: skip
        draw.text((x_of(max(n, 1)) + 3, yc), f"{n:,}{remark}", fill=_INK, font=small, anchor="lm")
        draw.text((x0 - 6, yc), name, fill=_INK, font=small, anchor="rm")
        draw.line([x0 - 4, yc, x0, yc], fill=_INK)
    for k in range(math.ceil(math.log10(lo)), math.floor(math.log10(hi)) + 1):
        x = x_of(10.0**k)
        draw.line([x, y1, x, y1 + 4], fill=_INK)
        draw.text((x, y1 + 6), count_label(10.0**k), fill=_INK, font=tick, anchor="mt")
    draw.rectangle([x0, y0, x1, y1], outline=_INK)
    draw.text(
        ((x0 + x1) / 2, height - 8), "candidates left (log scale)", fill=_INK, font=tick,
        anchor="md",
    )  # fmt: skip
    buf = io.BytesIO()
    image.save(buf, format="PNG", optimize=False)
    return buf.getvalue()
