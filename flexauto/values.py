"""Checked values: the primitives every format reader checks its fields with.

Float arrays of a given shape (finite, bounded), a string scalar, unit quaternions, time that
increases, integers and numbers in a range. Each function takes the
:class:`~flexauto.errors.FlexautoError` subclass its caller raises and turns a wrong value into
one such error whose message names where it was read, the value and what is accepted. The file
readers built on them are in :mod:`flexauto.files` (which re-exports these). Nothing here
imports anything of flexauto but :mod:`flexauto.errors` (the bottom layer).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from flexauto.errors import FlexautoError

__all__ = [
    "QUAT_TOL",
    "Error",
    "float_array",
    "float_in_range",
    "increasing_time",
    "int_in_range",
    "string_scalar",
    "unit_quaternions",
]

QUAT_TOL = 1e-3  # largest accepted deviation of a quaternion norm from 1

Error = type[FlexautoError]


def _fail(error: Error, message: str) -> FlexautoError:
    return error(message)


def _short(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def float_array(
    value: npt.ArrayLike,
    where: str,
    error: Error,
    *,
    shape: tuple[int | None, ...],
    finite: bool = True,
    max_abs: float | None = None,
) -> np.ndarray:
    """``value`` as a float array of ``shape`` (``None``: any size on that axis).

    Raises:
        error: Not numeric (e.g. strings, booleans, objects), the wrong shape, NaN/inf
            (``finite``) or a magnitude above ``max_abs``; naming ``where`` and the value.
    """
    try:
        arr = np.asarray(value) if not isinstance(value, np.ndarray) else value
    except (ValueError, TypeError, OverflowError):  # ragged lists, huge integers
        raise _fail(
            error, f"{where}: expected numbers of shape {shape}, got {_short(value)}"
        ) from None
    want = (
        "("
        + ", ".join("N" if s is None else str(s) for s in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )
    if arr.dtype.kind not in "iuf":
        raise _fail(error, f"{where}: expected numbers of shape {want}, got dtype {arr.dtype} "
                    f"{_short(arr.tolist() if arr.size < 8 else arr.shape)}")  # fmt: skip
    if arr.ndim != len(shape) or any(
        s is not None and s != n for s, n in zip(shape, arr.shape, strict=False)
    ):
        raise _fail(error, f"{where}: shape {arr.shape}, expected {want}")
    out = arr.astype(float)
    if finite and not np.all(np.isfinite(out)):
        idx = np.argwhere(~np.isfinite(out))[0]
        raise _fail(error, f"{where}: value {out[tuple(idx)]} at index {tuple(int(i) for i in idx)}"
                    " is not finite; expected finite numbers")  # fmt: skip
    if max_abs is not None and out.size and float(np.max(np.abs(out))) > max_abs:
        idx = np.unravel_index(int(np.argmax(np.abs(out))), out.shape)
        raise _fail(error, f"{where}: value {out[idx]:g} at index {tuple(int(i) for i in idx)} "
                    f"is out of range; accepted |value| <= {max_abs:g}")  # fmt: skip
    return out


def string_scalar(value: np.ndarray, where: str, error: Error) -> str:
    """A 0-d string array (how ``.npz`` files store JSON text) as ``str``."""
    arr = np.asarray(value)
    if arr.shape != () or arr.dtype.kind != "U":
        raise _fail(
            error, f"{where}: expected a text scalar, got dtype {arr.dtype} shape {arr.shape}"
        )
    return str(arr)


def unit_quaternions(
    q: npt.ArrayLike, where: str, error: Error, *, tol: float | None = QUAT_TOL
) -> np.ndarray:
    """Unit quaternions ``(w, x, y, z)``, renormalised.  # (4,) or (N, 4)

    Args:
        q: Quaternion(s), finite.
        where: The file and field, for the message.
        error: Error class to raise.
        tol: Largest accepted deviation of a norm from 1; ``None`` accepts any norm above
            1e-6 (the quaternion is only a direction).

    Raises:
        error: A zero (or near-zero) quaternion, or a norm off by more than ``tol``.
    """
    arr = np.asarray(q, dtype=float)
    flat = arr.reshape(-1, 4)
    norms = np.linalg.norm(flat, axis=1)
    bad = np.flatnonzero(
        (norms < 1e-6) | ((np.abs(norms - 1.0) > tol) if tol is not None else False)
    )
    if bad.size:
        k = int(bad[0])
        at = f" at step {k}" if arr.ndim > 1 else ""
        accepted = (
            f"a unit quaternion (norm 1 +- {tol})" if tol is not None else "a nonzero quaternion"
        )
        raise _fail(error, f"{where}: quaternion {flat[k].tolist()}{at} has norm {norms[k]:.6g}; "
                    f"expected {accepted}")  # fmt: skip
    return (flat / norms[:, None]).reshape(arr.shape)


def increasing_time(
    t: npt.ArrayLike, where: str, error: Error, *, min_steps: int = 2
) -> np.ndarray:
    """Time stamps that are finite and strictly increasing [s].  # (T,)

    Raises:
        error: Fewer than ``min_steps`` steps, a NaN/inf, or a step that does not increase
            (naming the index and both values).
    """
    arr = float_array(t, where, error, shape=(None,))
    if arr.size < min_steps:
        raise _fail(error, f"{where}: {arr.size} time steps, at least {min_steps} are needed")
    bad = np.flatnonzero(np.diff(arr) <= 0)
    if bad.size:
        k = int(bad[0])
        raise _fail(error, f"{where}: time {float(arr[k + 1])!r} at step {k + 1} does not increase "
                    f"(previous {float(arr[k])!r}); expected strictly increasing time")  # fmt: skip
    return arr


def int_in_range(value: object, name: str, lo: int, hi: int, error: Error) -> int:
    """An integer option or field within ``lo..hi`` (booleans are not integers).

    Raises:
        error: Not an integer or out of range, naming ``name``, the value and the range.
    """
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise _fail(error, f"{name} = {_short(value)}: expected an integer {lo}..{hi}")
    if not lo <= int(value) <= hi:
        raise _fail(error, f"{name} = {value}: out of range; accepted {lo}..{hi}")
    return int(value)


def float_in_range(
    value: object, name: str, lo: float, hi: float, error: Error, *, open_low: bool = False
) -> float:
    """A finite number within ``lo..hi`` (``(lo..hi]`` with ``open_low``).

    Raises:
        error: Not a number, NaN/inf or out of range, naming ``name``, the value and the range.
    """
    accepted = f"{'(' if open_low else '['}{lo:g}, {hi:g}]"
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise _fail(error, f"{name} = {_short(value)}: expected a number in {accepted}")
    v = float(value)
    if not math.isfinite(v) or v > hi or v < lo or (open_low and v == lo):
        raise _fail(error, f"{name} = {v:g}: out of range; accepted {accepted}")
    return v
