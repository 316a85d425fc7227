"""funnel.png drawn with Pillow (flexauto/synthesis/funnel_png.py) and toppra imported
without matplotlib (flexauto/synthesis/_toppra.py)."""

from __future__ import annotations

import io
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from flexauto.errors import SynthesisError
from flexauto.synthesis.funnel_png import FunnelFigure, count_label, png

FIGURE = FunnelFigure(
    labels=("orderings", "rules", "dof", "kinematic+static", "closed loop"),
    left=(9_864_100, 83, 76, 5, 0),
    title="funnel: 160 tree nodes explored; cuts: rules 6, dof 7",
)
BAR = (0x4C, 0x72, 0xB0)


def _pixels(data: bytes) -> np.ndarray:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _bar_lengths(img: np.ndarray) -> list[int]:
    """Bar pixels along each bar row's middle, top to bottom."""
    bar = np.all(img == BAR, axis=2)
    rows = np.flatnonzero(bar.any(axis=1))
    groups = np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1)
    return [int(bar[g[len(g) // 2]].sum()) for g in groups]


def test_png_is_the_funnel_at_90_dpi() -> None:
    img = _pixels(png(FIGURE))
    assert img.shape == (round((0.45 * 5 + 1.2) * 90), 675, 3)
    lengths = _bar_lengths(img)
    assert len(lengths) == 5  # one bar per row, the empty closed-loop row too (0.8 on the axis)
    # log axis: the lengths' differences are the decades between the counts
    px_per_decade = (lengths[0] - lengths[1]) / np.log10(9_864_100 / 83)
    assert px_per_decade > 40
    for n, m, a, b in ((83, 76, 1, 2), (76, 5, 2, 3), (5, 0.8, 3, 4)):
        assert lengths[a] - lengths[b] == pytest.approx(px_per_decade * np.log10(n / m), abs=2)


def test_png_is_deterministic_and_follows_the_counts() -> None:
    a, b = png(FIGURE), png(FIGURE._replace(left=(9_864_100, 83, 76, 5, 1)))
    assert a == png(FIGURE) and a != b


def test_png_refuses_rows_without_counts() -> None:
    with pytest.raises(
        SynthesisError, match=r"5 labels \['orderings', .* but 4 counts \[9864100, 83, 76, 5\]"
    ):
        png(FIGURE._replace(left=(9_864_100, 83, 76, 5)))


def test_tick_labels_are_plain_text() -> None:
    assert [count_label(10.0**k) for k in range(0, 7)] == [
        "1", "10", "100", "1,000", "1e4", "1e5", "1e6",
    ]  # fmt: skip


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


def test_png_writes_the_remarks_beside_the_counts() -> None:
    remarks = ("", "", "", "", " (ran 1; 2 not run: ranked below the best, which tracks)")
    with_text = png(FIGURE._replace(remarks=remarks))
    assert with_text != png(FIGURE)
    assert _bar_lengths(_pixels(with_text)) == _bar_lengths(_pixels(png(FIGURE)))
    assert png(FIGURE._replace(remarks=("",) * 5)) == png(FIGURE)


def test_png_refuses_remarks_that_are_not_one_per_label() -> None:
    with pytest.raises(SynthesisError, match=r"5 labels .* but 1 remarks \[' \(ran 1\)'\]"):
        png(FIGURE._replace(remarks=(" (ran 1)",)))
