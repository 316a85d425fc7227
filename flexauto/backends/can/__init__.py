"""CAN backend: CiA 402 drives over python-can + canopen, module discovery and a CAN twin."""

from __future__ import annotations

from flexauto.backends.can.busload import BusLoad, check_busload, frame_bits
from flexauto.backends.can.units import AxisUnits

__all__ = ["AxisUnits", "BusLoad", "check_busload", "frame_bits"]
