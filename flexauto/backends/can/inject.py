"""Faults the CAN twin (and the master, for SYNC overruns) can inject, parsed from text.

========================  ===========================================================
``drop:0.01``             every PDO frame (both directions) is lost with probability 0.01
``fault:3@1.5s``          node 3 enters FAULT at 1.5 s (statusword fault bit + EMCY 0x2310)
``emcy:3@1.5s``           node 3 sends an EMCY (0x4310, drive temperature) at 1.5 s, no fault bit
``node-timeout:5@2.0s``   node 5 is cut off the bus at 2.0 s (sends and hears nothing)
``heartbeat:5@2.0s``      node 5 stops its heartbeat at 2.0 s (PDOs continue)
``bus-error@1.0s``        one error frame appears on the bus at 1.0 s (counted, not fatal)
``error-burst@1.0s``      a burst of error frames (twice the config's ``error_burst``) at 1.0 s
``master-silent@1.0s``    the master stops sending anything at 1.0 s (SYNC, PDOs, heartbeat)
``overrun@1.0s``          the master's cycle at 1.0 s starts 10 periods past its deadline
``boot-fault``            every drive powers up in FAULT (as PowerBalls often do); a reset clears it
========================  ===========================================================

Times are plant time [s] (the twin's clock, which advances with SYNC).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

from flexauto.errors import BackendError

__all__ = ["Injection", "parse_injections"]

Kind = Literal[
    "drop",
    "fault",
    "emcy",
    "node-timeout",
    "heartbeat",
    "bus-error",
    "error-burst",
    "master-silent",
    "overrun",
    "boot-fault",
]
_BUS_KINDS = ("bus-error", "error-burst", "master-silent", "overrun")
_NODE_KINDS = ("fault", "emcy", "node-timeout", "heartbeat")
_TIMED = re.compile(r"^(?P<kind>[a-z-]+)(?::(?P<node>\d+))?@(?P<t>[0-9.]+)s?$")


@dataclass(frozen=True)
class Injection:
    """One injected fault.

    Attributes:
        kind: What happens (see the module table).
        node: Node id it hits (node faults), else 0.
        t: Plant time it starts [s] (``drop``: 0, it lasts the whole run).
        probability: Frame loss probability (``drop``), else 0.
    """

    kind: Kind
    node: int = 0
    t: float = 0.0
    probability: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Injection:
        """From ``drop:0.01``, ``fault:3@1.5s``, ``bus-error@1.0s`` ...

        Raises:
            BackendError: The text matches none of the forms.
        """
        s = text.strip().lower()
        forms = (
            "drop:P, fault:N@Ts, emcy:N@Ts, node-timeout:N@Ts, heartbeat:N@Ts, bus-error@Ts, "
            "error-burst@Ts, master-silent@Ts, overrun@Ts, boot-fault"
        )
        if s == "boot-fault":
            return cls("boot-fault")
        if s.startswith("drop:"):
            try:
                p = float(s[5:])
            except ValueError:
                p = -1.0
            if not 0.0 <= p <= 1.0:
                raise BackendError(f"--inject {text!r}: drop probability must be in [0, 1]")
            return cls("drop", probability=p)
        m = _TIMED.match(s)
        if m is None or m["kind"] not in (*_NODE_KINDS, *_BUS_KINDS):
            raise BackendError(f"--inject {text!r} is not one of {forms}")
        kind = m["kind"]
        if (kind in _NODE_KINDS) != (m["node"] is not None):
            raise BackendError(f"--inject {text!r}: write it as one of {forms}")
        try:
            t = float(m["t"])
        except ValueError:
            raise BackendError(f"--inject {text!r}: bad time {m['t']!r}") from None
        return cls(kind, int(m["node"] or 0), t)  # type: ignore[arg-type]

    def __str__(self) -> str:
        if self.kind == "drop":
            return f"drop:{self.probability:g}"
        if self.kind == "boot-fault":
            return "boot-fault"
        node = f":{self.node}" if self.kind in _NODE_KINDS else ""
        return f"{self.kind}{node}@{self.t:g}s"


def parse_injections(items: Iterable[str | Injection] | str | None) -> tuple[Injection, ...]:
    """Parse a list (or one comma-separated string) of injections."""
    if items is None:
        return ()
    if isinstance(items, str):
        items = [p for p in items.split(",") if p.strip()]
    return tuple(i if isinstance(i, Injection) else Injection.parse(i) for i in items)
