"""Demonstrations: file I/O with validation, trimming, time rescaling, a synthetic demonstrator.

Entry point: :meth:`DemoSet.from_folder`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto._lazy import lazy_exports

if TYPE_CHECKING:
    from flexauto.demos.capture import Layout, import_recording
    from flexauto.demos.demoset import Demonstration, DemoSet, parse_trim
    from flexauto.demos.io import (
        frames_to_json,
        read_csv,
        read_frames_json,
        write_csv,
        write_frames_json,
    )
    from flexauto.demos.preprocess import motion_bounds, sign_continuous
    from flexauto.demos.synthetic import HumanVariation, demonstrate
    from flexauto.demos.taskfamily import TaskFamily

__all__ = [
    "DemoSet",
    "Demonstration",
    "HumanVariation",
    "Layout",
    "TaskFamily",
    "demonstrate",
    "frames_to_json",
    "import_recording",
    "motion_bounds",
    "parse_trim",
    "read_csv",
    "read_frames_json",
    "sign_continuous",
    "write_csv",
    "write_frames_json",
]

__getattr__, __dir__ = lazy_exports(__name__, __file__)
