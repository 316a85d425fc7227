"""toppra, imported without matplotlib.

``toppra.algorithm`` and ``toppra.parametrizer`` import ``matplotlib.pyplot`` at module level
for their debugging plots (``compute_feasible_sets`` / ``plot_parametrization`` helpers that
synthesis never calls). That import is about 0.3 s of CPU (matplotlib's figure, text and
font machinery) in every process that imports the time-scaling stage, ``flexauto
synthesize`` first, which draws no matplotlib figure (:mod:`flexauto.synthesis.funnel_png`).

:func:`load` imports toppra with two stand-in modules in ``sys.modules`` for ``matplotlib``
and ``matplotlib.pyplot`` while toppra's modules execute, and removes them again afterwards,
so a later ``import matplotlib`` loads the real library. toppra's ``plt`` names keep the
stand-in for ``matplotlib.pyplot``: its first attribute read imports the real pyplot and
forwards to it, so toppra's plotting helpers still work. When matplotlib is loaded already,
toppra is imported as usual.
"""

from __future__ import annotations

import sys
from types import ModuleType
from typing import Any

__all__ = ["load", "toppra"]


class _Pyplot(ModuleType):
    """Stands for ``matplotlib.pyplot`` in toppra's modules; imports it on first use."""

    def __getattr__(self, name: str) -> Any:
        import matplotlib.pyplot as plt  # (the real one: the stand-ins are gone by then)

        return getattr(plt, name)


def load() -> ModuleType:
    """``toppra`` with ``toppra.algorithm`` and ``toppra.constraint``, without importing
    matplotlib (unless it is imported already)."""
    if "toppra" in sys.modules or "matplotlib" in sys.modules:
        return _import()
    package = ModuleType(
        "matplotlib", "stand-in while toppra is imported (flexauto.synthesis._toppra)"
    )
    pyplot = _Pyplot("matplotlib.pyplot", "imports matplotlib.pyplot on first use")
    package.pyplot = pyplot  # type: ignore[attr-defined]  # ``import matplotlib.pyplot as plt``
    sys.modules["matplotlib"], sys.modules["matplotlib.pyplot"] = package, pyplot
    try:
        return _import()
    finally:
        for name in ("matplotlib.pyplot", "matplotlib"):
            if sys.modules.get(name) in (package, pyplot):
                del sys.modules[name]


def _import() -> ModuleType:
    import toppra
    import toppra.algorithm
    import toppra.constraint

    return toppra


toppra = load()
