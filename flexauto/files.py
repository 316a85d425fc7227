"""Safe reading of input files: the primitives every format reader is built on.

Each function takes the :class:`~flexauto.errors.FlexautoError` subclass its caller raises
(``DemoError`` for demonstrations, ``SynthesisError`` for a task, ...) and turns everything a
broken, hostile or just wrong file can do -- undecodable bytes, a truncated zip, deep nesting,
a huge declared array, a wrong shape or dtype, NaN, a zero quaternion, time running backwards,
an unknown key -- into one such error whose message names the file, the field and the value.
Nothing here imports anything of flexauto but :mod:`flexauto.errors` (the bottom layer).
"""

from __future__ import annotations

import json
import math
import tomllib
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from flexauto.errors import FlexautoError

__all__ = [
    "MAX_JSON_DEPTH",
    "MAX_NPZ_BYTES",
    "MAX_TEXT_BYTES",
    "QUAT_TOL",
    "check_keys",
    "float_array",
    "float_in_range",
    "increasing_time",
    "int_in_range",
    "json_text",
    "load_npz",
    "parse_json",
    "read_json",
    "read_text",
    "read_toml",
    "string_scalar",
    "table",
    "unit_quaternions",
]

MAX_TEXT_BYTES = 64 * 2**20  # largest text input (CSV, JSON, TOML, XML) [bytes]
MAX_JSON_DEPTH = 32  # deepest accepted nesting of JSON arrays/objects
MAX_NPZ_BYTES = 2 * 2**30  # largest total uncompressed array data of one .npz [bytes]
QUAT_TOL = 1e-3  # largest accepted deviation of a quaternion norm from 1

Error = type[FlexautoError]


def _fail(error: Error, message: str) -> FlexautoError:
    return error(message)


def _short(value: object, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_bytes(path: str | Path, error: Error, *, max_bytes: int = MAX_TEXT_BYTES) -> bytes:
    """The content of ``path``, at most ``max_bytes`` long.

    Raises:
        error: Missing, a folder, unreadable or larger than ``max_bytes``.
    """
    path = Path(path)
    try:
        if path.is_dir():
            raise _fail(error, f"{path}: is a folder, expected a file")
        size = path.stat().st_size
        if size > max_bytes:
            raise _fail(error, f"{path}: {size} bytes, at most {max_bytes} are accepted")
        with path.open("rb") as fh:
            data = fh.read(max_bytes + 1)
    except FileNotFoundError:
        raise _fail(error, f"{path}: no such file") from None
    except OSError as exc:
        raise _fail(error, f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise _fail(error, f"{path}: more than {max_bytes} bytes")
    return data


def read_text(path: str | Path, error: Error, *, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of ``path`` (a BOM is dropped).

    Raises:
        error: Unreadable, too large, or not UTF-8 (naming the byte offset and the byte).
    """
    data = read_bytes(path, error, max_bytes=max_bytes)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        bad = data[exc.start : exc.start + 1]
        raise _fail(
            error, f"{path}: not UTF-8 text (byte {bad!r} at offset {exc.start}); expected UTF-8"
        ) from None
    if "\x00" in text:
        raise _fail(error, f"{path}: contains a NUL character at offset {text.index(chr(0))}")
    return text


def _depth(doc: Any) -> int:
    """Nesting depth of a parsed JSON document (iterative: safe on any depth)."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, dict | list):
            deepest = max(deepest, d)
            stack.extend((v, d + 1) for v in (node.values() if isinstance(node, dict) else node))
    return deepest


def parse_json(
    text: str,
    source: str,
    error: Error,
    *,
    max_depth: int = MAX_JSON_DEPTH,
    allow_nan: bool = False,
) -> Any:
    """Parse JSON text; ``source`` names where it came from (a file, ``file: field``).

    NaN/Infinity literals (unless ``allow_nan``) and duplicate keys are refused; nesting is
    limited to ``max_depth``.

    Raises:
        error: Invalid JSON, NaN/Infinity, a duplicate key or too deep nesting.
    """

    def constant(name: str) -> Any:
        raise ValueError(f"{name} is not a number JSON allows")

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in items:
            if k in out:
                raise ValueError(f"duplicate key {k!r}")
            out[k] = v
        return out

    try:
        doc = json.loads(
            text, parse_constant=None if allow_nan else constant, object_pairs_hook=pairs
        )
    except json.JSONDecodeError as exc:
        raise _fail(
            error, f"{source}: invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except RecursionError:
        raise _fail(
            error, f"{source}: JSON nested too deeply (at most {max_depth} levels)"
        ) from None
    except ValueError as exc:
        raise _fail(error, f"{source}: invalid JSON: {exc}") from None
    depth = _depth(doc)
    if depth > max_depth:
        raise _fail(error, f"{source}: JSON nested {depth} levels deep, at most {max_depth}")
    return doc


def _strict(value: Any) -> Any:
    """``value`` with numpy values as Python ones and every non-finite float as ``None``."""
    if isinstance(value, Mapping):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_strict(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_text(doc: Any, *, indent: int | None = 2) -> str:
    """``doc`` as strict JSON text (RFC 8259): an infinite or NaN number -- a module with no
    torque limit, a metric over no samples -- is written ``null``, never the ``Infinity`` /
    ``NaN`` literals that standard JSON readers (and :func:`parse_json`) refuse; numpy arrays
    and scalars become lists and numbers.

    Raises:
        TypeError: A value JSON cannot hold (a bug of the caller, not bad input).
    """
    return json.dumps(_strict(doc), indent=indent, allow_nan=False)


def read_json(
    path: str | Path,
    error: Error,
    *,
    max_bytes: int = MAX_TEXT_BYTES,
    max_depth: int = MAX_JSON_DEPTH,
    allow_nan: bool = False,
) -> Any:
    """Read and parse a JSON file (see :func:`parse_json`)."""
    return parse_json(read_text(path, error, max_bytes=max_bytes), str(path), error,
                      max_depth=max_depth, allow_nan=allow_nan)  # fmt: skip


def read_toml(path: str | Path, error: Error, *, max_bytes: int = MAX_TEXT_BYTES) -> dict[str, Any]:
    """Read and parse a TOML file.

    Raises:
        error: Unreadable, not UTF-8, or not valid TOML (with the parser's line and column).
    """
    text = read_text(path, error, max_bytes=max_bytes)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise _fail(error, f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise _fail(error, f"{path}: TOML nested too deeply") from None


def table(value: object, where: str, error: Error) -> dict[str, Any]:
    """``value`` as a TOML table / JSON object, or ``error`` naming ``where``."""
    if not isinstance(value, dict):
        raise _fail(error, f"{where}: expected a table/object, got {_short(value)}")
    return value


def check_keys(
    mapping: Mapping[str, Any], accepted: Iterable[str], where: str, error: Error
) -> None:
    """Refuse keys of ``mapping`` outside ``accepted``, naming the key and the accepted ones.

    Raises:
        error: An unknown key (e.g. a typo such as ``required_dofs`` or ``[robott]``).
    """
    known = list(accepted)
    unknown = [k for k in mapping if k not in known]
    if unknown:
        raise _fail(
            error, f"{where}: unknown key {unknown[0]!r}; accepted keys: {', '.join(known)}"
        )


def _declared_bytes(zf: zipfile.ZipFile, name: str) -> int:
    """The data size a ``.npy`` member declares in its header [bytes]."""
    with zf.open(name) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
        else:
            shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
    if dtype.hasobject:
        raise ValueError(f"array {name!r} holds Python objects")
    return math.prod(shape) * dtype.itemsize


def load_npz(
    path: str | Path,
    error: Error,
    *,
    required: Iterable[str] = (),
    max_bytes: int = MAX_NPZ_BYTES,
) -> dict[str, np.ndarray]:
    """All arrays of a ``.npz`` file (no pickles), after checking their declared sizes.

    Raises:
        error: Missing, not a zip, truncated, corrupt, an object array, more than
            ``max_bytes`` of data, or a ``required`` array missing (naming it and what is there).
    """
    path = Path(path)
    if not path.is_file():
        raise _fail(error, f"{path}: no such file" if not path.exists() else f"{path}: not a file")
    try:
        with zipfile.ZipFile(path) as zf:
            total = sum(_declared_bytes(zf, n) for n in zf.namelist() if n.endswith(".npy"))
            if total > max_bytes:
                raise _fail(error, f"{path}: declares {total} bytes of arrays, at most {max_bytes}")
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.asarray(z[k]) for k in z.files}
    except FlexautoError:
        raise
    except MemoryError:
        raise _fail(error, f"{path}: arrays too large for memory") from None
    except Exception as exc:  # zipfile, zlib, numpy's header parser: any of them means corrupt
        raise _fail(
            error, f"{path}: not a readable .npz ({type(exc).__name__}: {_short(str(exc), 120)})"
        ) from None
    missing = [k for k in required if k not in data]
    if missing:
        raise _fail(error, f"{path}: missing array(s) {missing}; it has {sorted(data)}")
    return data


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
