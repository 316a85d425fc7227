"""The one reader of ``traj.npz`` (the task trajectory file of DESIGN.md).

Every stage that takes a trajectory file (``check``, ``synthesize``, ``run``, the library's
:meth:`TaskTrajectory.load`) reads it here, so a file one stage refuses is refused by all,
with the same message: time finite and strictly increasing, positions finite (within
``MAX_POSITION``), unit quaternions, covariances ``(T, 6, 6)`` finite and symmetric, extras by
name ``(T,)``, and ``frames_json`` a valid ``frames.json`` document.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexauto.demos.io import frames_from_doc
from flexauto.errors import FlexautoError, PbdError
from flexauto.files import (
    float_array,
    increasing_time,
    load_npz,
    parse_json,
    string_scalar,
    unit_quaternions,
)

__all__ = ["MAX_POSITION", "MAX_STEPS", "MAX_TIME", "read_traj"]

MAX_STEPS = 1_000_000  # most time steps of a trajectory file
MAX_TIME = 1e6  # largest accepted |t| [s]
MAX_POSITION = 1e3  # largest accepted |coordinate| of the tool position [m]
QUAT_TOL = 1e-2  # accepted deviation of a stored quaternion norm from 1 (renormalised)


def _extras(data: dict[str, np.ndarray], src: str, T: int, error: type[FlexautoError]) -> list[str]:
    if "extra_names" not in data:
        return []
    names = parse_json(string_scalar(data["extra_names"], f"{src}: extra_names", error),
                       f"{src}: extra_names", error)  # fmt: skip
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise error(f"{src}: extra_names = {names!r}: expected a JSON list of names")
    for n in names:
        if n not in data:
            raise error(f"{src}: extra '{n}' is listed in extra_names but has no array")
        float_array(data[n], f"{src}: {n}", error, shape=(T,), max_abs=MAX_TIME)
        if f"{n}_var" in data:
            float_array(data[f"{n}_var"], f"{src}: {n}_var", error, shape=(T,), max_abs=MAX_TIME)
    return names


def read_traj(path: str | Path, error: type[FlexautoError] = PbdError) -> dict[str, np.ndarray]:
    """The validated arrays of a ``traj.npz``.

    Returns:
        ``t`` (T,) [s], ``position`` (T, 3) [m], ``quaternion`` (T, 4) (renormalised), and
        where present ``covariance`` (T, 6, 6), the extras and their ``*_var`` (T,),
        ``frames_json`` (0-d text) and ``extra_names``; unknown arrays are kept as they are.

    Raises:
        error: Not a readable ``.npz``, a required array missing, a wrong shape or dtype, a
            NaN/inf, time not strictly increasing, a zero or non-unit quaternion, a bad
            covariance or a malformed ``frames_json``; the message names the file, the array,
            the step and the value.
    """
    src = str(path)
    data = load_npz(path, error, required=("t", "position", "quaternion"))
    t = increasing_time(data["t"], f"{src}: t", error)
    T = t.size
    if T > MAX_STEPS:
        raise error(f"{src}: t has {T} steps; accepted 2..{MAX_STEPS}")
    float_array(t, f"{src}: t", error, shape=(T,), max_abs=MAX_TIME)
    out = dict(data)
    out["t"] = t
    out["position"] = float_array(
        data["position"], f"{src}: position", error, shape=(T, 3), max_abs=MAX_POSITION
    )
    q = float_array(data["quaternion"], f"{src}: quaternion", error, shape=(T, 4), max_abs=1e6)
    out["quaternion"] = unit_quaternions(q, f"{src}: quaternion", error, tol=QUAT_TOL)
    if "covariance" in data:
        cov = float_array(data["covariance"], f"{src}: covariance", error, shape=(T, 6, 6),
                          max_abs=1e6)  # fmt: skip
        asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(initial=0.0)
        scale = max(1.0, float(np.abs(cov).max(initial=0.0)))
        if asym > 1e-6 * scale:
            raise error(f"{src}: covariance is not symmetric (off by {asym:.3g})")
        var = np.diagonal(cov, axis1=1, axis2=2)  # (T, 6)
        if var.size and var.min() < 0:  # a variance below zero: no covariance at all
            step, axis = np.unravel_index(int(np.argmin(var)), var.shape)
            raise error(
                f"{src}: covariance[{step}] has variance {var[step, axis]:.3g} < 0 on its "
                f"diagonal (entry {axis}); accepted: symmetric, variances >= 0"
            )
        out["covariance"] = cov
    _extras(data, src, T, error)
    if "frames_json" in data:
        where = f"{src}: frames_json"
        doc = parse_json(string_scalar(data["frames_json"], where, error), where, error)
        if doc != {"frames": {}}:
            frames_from_doc(doc, where, error)
    return out
