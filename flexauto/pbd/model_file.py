"""The one reader of ``model.npz`` (a task model written by ``flexauto learn``).

It validates everything :meth:`TaskModel.reproduce` relies on before a model is built: the
format tag, the manifold (time, position, quaternion, extras), one frame name per frame, the
shapes ``priors (K,)``, ``means (P, K, A)``, ``covariances (P, K, d, d)``, ``data (P, N, A)``,
finite values, priors that are a distribution, unit quaternion means and symmetric positive
definite covariances.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from flexauto.errors import PbdError
from flexauto.files import float_array, load_npz, parse_json, string_scalar
from flexauto.pbd.context import FrameContext
from flexauto.pbd.manifold import Manifold

__all__ = ["FORMAT", "ModelFile", "read_model"]

FORMAT = "flexauto.pbd.TaskModel/1"
MAX_COMPONENTS = 1000
_META_KEYS = ("format", "kinds", "sizes", "frame_names", "extra_names", "demo_names",
              "duration", "log_likelihood", "n_iter", "n_samples")  # fmt: skip


class ModelFile(NamedTuple):
    """The validated content of a ``model.npz``."""

    meta: dict[str, Any]
    manifold: Manifold
    priors: np.ndarray  # (K,)
    means: np.ndarray  # (P, K, A)
    covariances: np.ndarray  # (P, K, d, d)
    data: np.ndarray  # (P, N, A)
    # phase (S,), anchor_mean (P, 3, m), gains (P, S, 4, m), explained (P, S, 2),
    # offset (P, S, 4, 3), or None
    context: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None


def _names(meta: dict[str, Any], key: str, src: str) -> tuple[str, ...]:
    names = meta.get(key)
    if not isinstance(names, list) or not all(isinstance(n, str) and n for n in names):
        raise PbdError(f"{src}: meta {key} = {names!r}: expected a list of names")
    if len(set(names)) != len(names):
        raise PbdError(f"{src}: meta {key} = {names!r}: names repeat")
    return tuple(names)


def _number(meta: dict[str, Any], key: str, src: str, *, integer: bool = False) -> float:
    v: Any = meta.get(key)
    ok = isinstance(v, int) if integer else isinstance(v, int | float)
    if isinstance(v, bool) or not ok or (integer and v < 0):
        kind = "a non-negative integer" if integer else "a number"
        raise PbdError(f"{src}: meta {key} = {v!r}: expected {kind}")
    return float(v)


def _meta(arrays: dict[str, np.ndarray], src: str) -> tuple[dict[str, Any], Manifold]:
    text = string_scalar(arrays["meta"], f"{src}: meta", PbdError)
    meta = parse_json(text, f"{src}: meta", PbdError, allow_nan=True)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else meta
        raise PbdError(f"{src}: not a flexauto task model (format {got!r}, expected {FORMAT!r})")
    missing = [k for k in _META_KEYS if k not in meta]
    if missing:
        raise PbdError(f"{src}: meta lacks {missing}")
    extras = _names(meta, "extra_names", src)
    want = Manifold.pose(n_extra=len(extras))
    if meta["kinds"] != list(want.kinds) or meta["sizes"] != list(want.sizes):
        raise PbdError(
            f"{src}: meta kinds/sizes {meta['kinds']!r}/{meta['sizes']!r}; a task model with "
            f"{len(extras)} extra(s) has {list(want.kinds)}/{list(want.sizes)}"
        )
    duration = _number(meta, "duration", src)
    if not 0 < duration <= 1e6:
        raise PbdError(f"{src}: meta duration = {duration!r} s; accepted (0, 1e6]")
    _number(meta, "log_likelihood", src)
    _number(meta, "n_iter", src, integer=True)
    _number(meta, "n_samples", src, integer=True)
    _names(meta, "frame_names", src)
    if "n_demos" in meta:
        _number(meta, "n_demos", src, integer=True)
    if not isinstance(meta.get("converged", True), bool):
        raise PbdError(f"{src}: meta converged = {meta['converged']!r}: expected true/false")
    if not isinstance(meta["demo_names"], list):
        raise PbdError(f"{src}: meta demo_names = {meta['demo_names']!r}: expected a list")
    return meta, want


def read_model(path: str | Path) -> ModelFile:
    """Read and validate a ``model.npz``.

    Raises:
        PbdError: Unreadable file, a missing or malformed array or meta entry, naming the
            file, the array or key and the value.
    """
    src = str(path)
    try:
        arrays = load_npz(path, PbdError, required=("meta", "priors", "means", "covariances",
                                                    "data"))  # fmt: skip
    except PbdError as exc:
        detail = str(exc).removeprefix(f"{src}: ")
        raise PbdError(f"{src}: not a flexauto task model ({detail})") from None
    meta, manifold = _meta(arrays, src)
    P, A, d = len(meta["frame_names"]), manifold.ambient_dim, manifold.tangent_dim
    if P < 1:
        raise PbdError(f"{src}: meta frame_names is empty; a task model has at least one frame")
    priors = float_array(arrays["priors"], f"{src}: priors", PbdError, shape=(None,))
    K = priors.size
    if not 1 <= K <= MAX_COMPONENTS:
        raise PbdError(f"{src}: priors has {K} components; accepted 1..{MAX_COMPONENTS}")
    if np.any(priors < 0) or abs(priors.sum() - 1.0) > 1e-6:
        raise PbdError(f"{src}: priors {priors.tolist()} are not a distribution (>= 0, sum 1)")
    means = float_array(arrays["means"], f"{src}: means", PbdError, shape=(P, K, A), max_abs=1e6)
    norms = np.linalg.norm(means[..., 4:8], axis=-1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        j, k = np.argwhere(np.abs(norms - 1.0) > 1e-3)[0]
        raise PbdError(f"{src}: means[{j}, {k}] quaternion has norm {norms[j, k]:.6g}, expected 1")
    cov = float_array(arrays["covariances"], f"{src}: covariances", PbdError, shape=(P, K, d, d),
                      max_abs=1e6)  # fmt: skip
    if np.abs(cov - np.swapaxes(cov, -1, -2)).max() > 1e-8 * max(1.0, np.abs(cov).max()):
        raise PbdError(f"{src}: covariances are not symmetric")
    try:
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise PbdError(f"{src}: covariances are not positive definite") from None
    data = float_array(arrays["data"], f"{src}: data", PbdError, shape=(P, None, A), max_abs=1e6)
    return ModelFile(meta, manifold, priors, means, cov, data, _context(arrays, src, P))


def _context(arrays: dict[str, np.ndarray], src: str, P: int):
    """The optional ``context_*`` arrays (a :class:`~flexauto.pbd.context.FrameContext`)."""
    # context_phase, _anchor_mean, _gains, _explained, _offset: as TaskModel.save writes them
    names = tuple(f"context_{f.name}" for f in dataclasses.fields(FrameContext))
    present = [n for n in names if n in arrays]
    if not present:
        return None
    if len(present) != len(names):
        missing = [n for n in names if n not in arrays]
        raise PbdError(f"{src}: has {present} but lacks {missing}; a context needs all five")
    phase = float_array(arrays[names[0]], f"{src}: {names[0]}", PbdError, shape=(None,))
    S = phase.size
    if S < 2 or np.any(np.diff(phase) <= 0):
        raise PbdError(f"{src}: {names[0]} must be at least 2 increasing phases")
    am = float_array(arrays[names[1]], f"{src}: {names[1]}", PbdError, shape=(P, 3, None),
                     max_abs=1e6)  # fmt: skip
    m = am.shape[2]
    if m != 4 * (P - 1):
        raise PbdError(f"{src}: {names[1]} has {m} anchors; {P} frames have {4 * (P - 1)}")
    gains = float_array(arrays[names[2]], f"{src}: {names[2]}", PbdError, shape=(P, S, 4, m),
                        max_abs=1e6)  # fmt: skip
    expl = float_array(arrays[names[3]], f"{src}: {names[3]}", PbdError, shape=(P, S, 2))
    off = float_array(arrays[names[4]], f"{src}: {names[4]}", PbdError, shape=(P, S, 4, 3),
                      max_abs=1e6)  # fmt: skip
    return phase, am, gains, expl, off
