"""The rigid bodies of a capture setup, read from ``layout.toml`` (the format:
:mod:`flexauto.demos.capture`): each body's markers in its own frame [m], checked (3 or more,
finite, within ``_MAX_MARKER`` of the origin, not on one line, labels unique), and the gap and
residual limits."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexauto.errors import DemoError
from flexauto.files import check_keys, read_toml, table

__all__ = ["Layout"]

_MAX_MARKER = 10.0  # farthest a layout marker may lie from its body's origin [m]
_MIN_SPREAD = 1e-3  # least spread of a body's markers off their best line [m]


@dataclass(frozen=True)
class Layout:
    """Rigid bodies of a capture setup.

    Attributes:
        tool: Marker positions in the tool (tcp) frame [m], by label.  # each (3,)
        frames: Per task frame, marker positions in that frame [m], by label.
        max_gap: Longest occlusion interpolated [s].
        max_residual: Largest RMS residual of a rigid fit [m].
        source: Where it was read from.
    """

    tool: dict[str, np.ndarray]
    frames: dict[str, dict[str, np.ndarray]]
    max_gap: float = 0.1
    max_residual: float = 0.002
    source: str = "layout"

    @classmethod
    def load(cls, path: str | Path) -> Layout:
        """Read ``layout.toml``.

        Raises:
            DemoError: Unknown keys, a body with fewer than 3 markers, a marker that is not 3
                numbers, a label used twice, non-positive limits.
        """
        src = str(path)
        doc = read_toml(path, DemoError)
        check_keys(doc, ("tool", "frames", "limits"), src, DemoError)
        tool = cls._markers(table(doc.get("tool"), f"{src}: [tool]", DemoError), f"{src}: [tool]")
        frames = {}
        for name, body in table(doc.get("frames", {}), f"{src}: [frames]", DemoError).items():
            where = f"{src}: [frames.{name}]"
            frames[name] = cls._markers(table(body, where, DemoError), where)
        if not frames:
            raise DemoError(f"{src}: no [frames.<name>.markers]; at least one task frame needed")
        labels = [m for b in (tool, *frames.values()) for m in b]
        dup = sorted({m for m in labels if labels.count(m) > 1})
        if dup:
            raise DemoError(f"{src}: marker label(s) {dup} used by more than one body")
        lim = table(doc.get("limits", {}), f"{src}: [limits]", DemoError)
        check_keys(lim, ("max_gap", "max_residual"), f"{src}: [limits]", DemoError)
        vals = {}
        for key, default in (("max_gap", 0.1), ("max_residual", 0.002)):
            v = lim.get(key, default)
            if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
                raise DemoError(f"{src}: [limits] {key} = {v!r}: expected a positive number")
            vals[key] = float(v)
        return cls(tool, frames, vals["max_gap"], vals["max_residual"], src)

    @staticmethod
    def _markers(body: dict, where: str) -> dict[str, np.ndarray]:
        check_keys(body, ("markers",), where, DemoError)
        marks = table(body.get("markers"), f"{where}.markers", DemoError)
        out = {}
        for label, xyz in marks.items():
            ok = isinstance(xyz, list) and len(xyz) == 3
            if not ok or not all(
                isinstance(c, int | float) and not isinstance(c, bool) for c in xyz
            ):
                raise DemoError(f"{where}.markers {label} = {xyz!r}: expected [x, y, z] in metres")
            out[label] = np.asarray(xyz, dtype=float)
            if not np.all(np.isfinite(out[label])) or np.abs(out[label]).max() > _MAX_MARKER:
                raise DemoError(
                    f"{where}.markers {label} = {xyz!r}: expected finite [x, y, z] in metres "
                    f"within {_MAX_MARKER:g} m of the body's origin (millimetres?)"
                )
        if len(out) < 3:
            raise DemoError(f"{where}.markers has {len(out)} marker(s); a rigid fit needs 3")
        pts = np.array(list(out.values()))  # (M, 3)
        spread = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)[1]
        if spread < _MIN_SPREAD:
            raise DemoError(
                f"{where}.markers {sorted(out)} lie on one line or coincide (spread off the "
                f"line {spread * 1e3:.3f} mm); a rigid fit needs 3 markers not on one line "
                f"(at least {_MIN_SPREAD * 1e3:g} mm off it)"
            )
        return out
