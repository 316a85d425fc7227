"""Figures and rerun recordings of every stage (the layer above the stages it draws)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.viz.run_record import save_run

__all__ = ["save_run"]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
