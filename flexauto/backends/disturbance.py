"""External force pulses on the tool, and their command-line spelling."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from flexauto.errors import BackendError

__all__ = ["ForcePulse"]

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True, eq=False)
class ForcePulse:
    """A constant force on the tool during ``[start, start + duration)``.

    Attributes:
        start: Start in task time (0 = the first tracking tick) [s].
        duration: Length [s].
        force: Force in world axes [N], applied at the tool body's centre of mass.  # (3,)
    """

    start: float
    duration: float
    force: np.ndarray

    def __post_init__(self) -> None:
        f = np.array(self.force, dtype=float).reshape(3)
        f.setflags(write=False)
        object.__setattr__(self, "force", f)
        if self.duration <= 0:
            raise BackendError(f"force pulse duration {self.duration} s must be positive")

    @classmethod
    def along(
        cls, magnitude: float, start: float, duration: float = 0.1, axis: npt.ArrayLike = (0, 1, 0)
    ) -> ForcePulse:
        """``magnitude`` [N] along the world ``axis`` (normalised)."""
        a = np.asarray(axis, dtype=float)
        return cls(start, duration, magnitude * a / np.linalg.norm(a))

    @classmethod
    def parse(cls, text: str) -> ForcePulse:
        """From ``"F@T[:D[:AXIS]]"``: ``F`` [N] at task time ``T`` [s] for ``D`` [s] (default
        0.1) along ``AXIS`` (``x``, ``y``, ``z``, ``-y`` or ``ax,ay,az``; default ``y``).
        A leading ``pulse:`` is accepted, e.g. ``pulse:20@4.0:0.1:y``.

        Raises:
            BackendError: Unparseable text, a NaN/inf, |F| above 1e4 N, T < 0 (before the
                task: never applied) or D <= 0.
        """
        body = text.removeprefix("pulse:")
        try:
            magnitude, rest = body.split("@", 1)
            parts = rest.split(":")
            if len(parts) > 3:  # '20@4:0.1:x:y' took x and dropped y
                raise ValueError(text)
            start = float(parts[0])
            duration = float(parts[1]) if len(parts) > 1 and parts[1] else 0.1
            axis_text = parts[2] if len(parts) > 2 else "y"
            sign = -1.0 if axis_text.startswith("-") else 1.0
            name = axis_text.lstrip("+-")
            if name in _AXES:
                axis = sign * np.array(_AXES[name])
            else:
                axis = sign * np.array([float(v) for v in name.split(",")])
                if axis.shape != (3,) or not np.linalg.norm(axis) > 0:
                    raise ValueError(axis_text)
            values = [float(magnitude), start, duration, *axis]
            if (
                not all(np.isfinite(values))
                or duration <= 0
                or start < 0
                or abs(float(magnitude)) > 1e4
            ):
                raise ValueError(text)
            return cls.along(float(magnitude), start, duration, axis)
        except (ValueError, IndexError):
            raise BackendError(
                f"cannot read force pulse {text!r}; write F@T[:D[:AXIS]], e.g. 20@4.0:0.1:y "
                "(20 N at task time 4.0 s for 0.1 s along world y; finite numbers, "
                "|F| <= 1e4 N, T >= 0 (0: the first tracking tick), D > 0)"
            ) from None

    def force_at(self, t: float) -> np.ndarray:
        """The force at task time ``t`` [s] (zero outside the pulse).  # (3,)"""
        if self.start <= t < self.start + self.duration:
            return self.force
        return np.zeros(3)

    def __repr__(self) -> str:
        f = np.array2string(self.force, precision=3, suppress_small=True)
        return f"ForcePulse(start={self.start:g} s, duration={self.duration:g} s, force={f} N)"
