"""What every rerun recording of flexauto shares: atomic files and covariance ellipsoids."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import numpy.typing as npt
import rerun as rr
from scipy.spatial.transform import Rotation

__all__ = ["ellipsoids", "recording"]


@contextmanager
def recording(path: Path, app_id: str) -> Iterator[rr.RecordingStream]:
    """A headless recording written to ``path`` atomically (temp file + rename) when the
    block ends; nothing is left behind when it raises."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    rec = rr.RecordingStream(app_id)
    try:
        rec.save(tmp)
        yield rec
        rec.flush()
        rec.disconnect()
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def ellipsoids(mu: npt.ArrayLike, cov: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres ``(K, 3)``, 2σ half sizes ``(K, 3)`` and xyzw quaternions ``(K, 4)`` of
    Gaussians with means ``mu (K, 3)`` and covariances ``cov (K, 3, 3)``."""
    w, v = np.linalg.eigh(np.asarray(cov, dtype=float))
    v = v * np.where(np.linalg.det(v) < 0, -1.0, 1.0)[:, None, None]
    return (
        np.asarray(mu, dtype=float),
        2.0 * np.sqrt(np.maximum(w, 0.0)),
        Rotation.from_matrix(v).as_quat(),
    )
