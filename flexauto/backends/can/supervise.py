"""Fault detection after each cycle: which supervised condition, if any, has tripped.

Checked in this order, first hit wins: a burst of error frames (``error_burst`` within
``error_window_ms``; single error frames are counted only), EMCY messages, per drive
(expected in this cycle) the statusword fault bit or more than ``missed_pdo_limit``
consecutive cycles without its transmit PDO (a *node timeout* when its heartbeat is late
too), and per node a heartbeat older than ``heartbeat_misses`` periods. A silent drive is
caught by the missed-PDO rule after ``missed_pdo_limit`` cycles (20 ms at the defaults), a
silent identity-only node by its heartbeat (150 ms).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from flexauto.backends.can import ds402
from flexauto.backends.can.faults import FaultKind

if TYPE_CHECKING:
    from flexauto.backends.can.cyclic import Cyclic

__all__ = ["EMCY_WAIT", "first_fault"]

EMCY_WAIT = 3  # cycles an EMCY waits for its node's statusword (fault bit or not)


def first_fault(c: Cyclic) -> tuple[FaultKind, int, str] | None:
    """``(kind, node id or 0, detail)`` of the first tripped condition, or None.

    Updates the per-drive missed-PDO counters of ``c`` for the current cycle.
    """
    cfg = c.p.config
    now = c.now()
    window = cfg.error_window_ms / 1000.0
    recent = sum(1 for t in c.error_times if now - t <= window + 1e-9)
    if recent >= cfg.error_burst:
        return (
            "bus-error",
            0,
            f"{recent} error frames within {cfg.error_window_ms} ms (limit {cfg.error_burst}; "
            f"{len(c.error_times)} in all)",
        )
    for node_id, code, k in c.emcy:
        fresh = c.rx_k.get(node_id, 0) >= k  # a statusword of the EMCY's cycle or later
        if not (fresh or c.sw.get(node_id, 0) & ds402.SW_FAULT) and c.k - k < EMCY_WAIT:
            continue  # its statusword may still be on its way (a late transmit PDO)
        if c.sw.get(node_id, 0) & ds402.SW_FAULT:
            return "drive-fault", node_id, f"EMCY error code 0x{code:04X} (drive fault)"
        return "emcy", node_id, f"EMCY error code 0x{code:04X} (the drive reports an error)"
    found: tuple[FaultKind, int, str] | None = None
    for nid in c.node_ids:
        if c.rx_k[nid] == c.k:
            c.missed[nid] = 0
            if c.sw[nid] & ds402.SW_FAULT and found is None:
                found = "drive-fault", nid, f"statusword 0x{c.sw[nid]:04X} has the fault bit"
            continue
        c.missed[nid] += 1
        c.missed_total += 1
        if c.missed[nid] > cfg.missed_pdo_limit and found is None:
            age = now - c.hb[nid]
            silent = cfg.heartbeat_ms and age > cfg.heartbeat_ms / 1000.0 + c.period
            found = (
                "node-timeout" if silent else "missed-pdo",
                nid,
                f"no transmit PDO for {c.missed[nid]} consecutive cycles (limit "
                f"{cfg.missed_pdo_limit}), last heartbeat {1000 * age:.0f} ms ago",
            )
    if found is not None or not cfg.heartbeat_ms:
        return found
    limit = cfg.heartbeat_misses * cfg.heartbeat_ms / 1000.0
    for nid, last in c.hb.items():
        if now - last > limit:
            return (
                "heartbeat",
                nid,
                f"no heartbeat for {1000 * (now - last):.0f} ms (limit "
                f"{cfg.heartbeat_misses} x {cfg.heartbeat_ms} ms)",
            )
    return None
