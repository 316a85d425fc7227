"""Force pulses' command-line spelling (flexauto/backends/disturbance.py)."""

from __future__ import annotations

import numpy as np
import pytest

from flexauto.backends.disturbance import ForcePulse
from flexauto.errors import BackendError


def test_a_fourth_field_is_refused() -> None:
    """'10@1:0.1:x:y' pushed along x and dropped the ':y' (exit 0)."""
    with pytest.raises(BackendError, match=r"cannot read force pulse '10@1:0.1:x:y'; write "
                       r"F@T\[:D\[:AXIS\]\]"):  # fmt: skip
        ForcePulse.parse("10@1:0.1:x:y")
    np.testing.assert_allclose(ForcePulse.parse("10@1:0.1:x").force, [10, 0, 0])
    np.testing.assert_allclose(ForcePulse.parse("10@1:0.1:0,0,2").force, [0, 0, 10])
