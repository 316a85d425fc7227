"""Where the shipped data lives: ``modules_xml/``, ``scenes/``, ``configs/``.

In a source checkout (``pip install -e .``) they sit beside the package; a regular install
puts them under ``<prefix>/share/flexauto/``; ``$FLEXAUTO_DATA`` overrides both.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["data_dir"]

_CHECKOUT = Path(__file__).resolve().parents[1]


def data_dir(name: str) -> Path:
    """The folder ``name`` (``modules_xml``, ``scenes`` or ``configs``) of the shipped data."""
    env = os.environ.get("FLEXAUTO_DATA")
    candidates = [Path(env)] if env else []
    candidates += [_CHECKOUT, Path(sys.prefix) / "share" / "flexauto"]
    for root in candidates:
        if (root / name).is_dir():
            return root / name
    return candidates[0] / name
