"""traj.npz reading (flexauto/pbd/traj_file.py): covariances whose variances are negative."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.errors import PbdError, SynthesisError
from flexauto.pbd.traj_file import read_traj

TRAJ = Path(__file__).parent / "fixtures" / "control" / "door_traj.npz"


def test_a_negative_variance_is_refused(tmp_path: Path) -> None:
    """'check' and 'synthesize' took a covariance of -1 x the reproduced one (exit 0)."""
    with np.load(TRAJ) as z:
        arrays = {k: z[k] for k in z.files}
    cov = arrays["covariance"].copy()
    cov[7, 4, 4] = -2e-4
    path = tmp_path / "traj.npz"
    np.savez(path, **{**arrays, "covariance": cov})
    for error in (PbdError, SynthesisError):
        said = rf"^{path}: covariance\[7\] has variance -0.0002 < 0 on its diagonal \(entry 4\)"
        with pytest.raises(error, match=said + "; accepted: symmetric, variances >= 0"):
            read_traj(path, error)
    np.testing.assert_array_equal(read_traj(TRAJ)["covariance"], arrays["covariance"])
