"""Safe reading of input files: the primitives every format reader is built on.

Each function takes the :class:`~flexauto.errors.FlexautoError` subclass its caller raises
(``DemoError`` for demonstrations, ``SynthesisError`` for a task, ...) and turns everything a
broken, hostile or just wrong file can do -- undecodable bytes, a truncated zip, deep nesting,
a huge declared array, a wrong shape or dtype, NaN, a zero quaternion, time running backwards,
an unknown key -- into one such error whose message names the file, the field and the value.
The checks of values read (shapes, NaN, quaternions, time, ranges) are in
:mod:`flexauto.values`, re-exported here. Nothing here imports anything of flexauto but
:mod:`flexauto.errors` and :mod:`flexauto.values` (the bottom layer).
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

from flexauto.errors import FlexautoError
from flexauto.values import (
    QUAT_TOL,
    Error,
    _fail,
    _short,
    float_array,
    float_in_range,
    increasing_time,
    int_in_range,
    string_scalar,
    unit_quaternions,
)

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
