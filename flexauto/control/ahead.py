"""The next tracking tick's CLIK step computed while the plant steps (issue 13).

The CLIK's step of tick ``k + 1`` (eq. (1) at the CLIK state, the Euler step, the ZOH shift:
:func:`~flexauto.control.fused_tick.clik_step`) depends on the reference and on the CLIK
state tick ``k`` left, not on the measurement of tick ``k + 1``. A loop whose plant steps
outside Python's GIL (MuJoCo's ``mj_step``) can therefore have a second thread compute it
while the plant steps: the tick then does only what needs the measurement (the guards, the
tracker's law). It is the same computation on the same operands in a ``Data`` of its own,
so the commands are the same bit for bit (``tests/test_control_ahead.py``); only where it
runs changes.

The hand-off is two locks (no polling): :meth:`ClikAhead.submit` posts the inputs (the
controller, after a tick), :meth:`ClikAhead.start` wakes the worker (the loop, right before
it steps the plant), :meth:`ClikAhead.take` waits for the result of those inputs (the next
tick). A job the worker has
not picked up by then is taken back and the tick computes it itself (a busy machine that
has not scheduled the worker costs no wait), and so is one the worker was woken for too
late (``LATE``, 25 us: its ~16 us step would end after the plant's step, ~30-55 us for the
door, and the loop would wait for the GIL); a result for other inputs (the controller left
the fast path) is never used. On one core, or on a loaded machine where the worker
waits for a core, this costs more than it saves: the loop turns it on only where a core is
free (:func:`worth_computing_ahead`).
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Sequence

from flexauto.control.fused_tick import ClikStep

__all__ = ["ClikAhead", "worth_computing_ahead"]

_Job = tuple[Sequence[float], list[float], list[float]]  # (row, q0, q̇0)
LATE = 25e-6  # [s] a worker woken later than this after start() leaves the job to the tick
_FAILED: _Job = ((), [], [])  # a failed job's inputs: no tick asks for these (lists are new)


class ClikAhead:
    """A worker thread that runs ``step(row, q0, q̇0)`` for the next tick.

    Args:
        step: The CLIK's step on a pinocchio ``Data`` of its own
            (``clik_step(ctl, own_data=True)``).
    """

    def __init__(
        self,
        step: Callable[[Sequence[float], list[float], list[float]], ClikStep | None],
        late: float | None = None,
    ) -> None:
        self._step = step
        self.late = LATE if late is None else late  # [s]
        self._started = 0.0  # perf_counter() at the last start()
        self._jobs: list[_Job] = []  # at most one; list.pop is the atomic claim
        self._result: tuple[_Job, ClikStep | None] | None = None
        self._go, self._done = threading.Lock(), threading.Lock()
        self._go.acquire()
        self._done.acquire()
        self._pending = False  # a job was submitted and not yet taken
        self._closed = False
        self.hits = 0  # ticks that used a step computed ahead
        self.misses = 0  # ticks that computed it themselves (not picked up, other inputs)
        self._thread = threading.Thread(target=self._run, name="clik-ahead", daemon=True)
        self._thread.start()

    def __repr__(self) -> str:
        return f"ClikAhead(hits={self.hits}, misses={self.misses}, closed={self._closed})"

    def _run(self) -> None:
        clock = time.perf_counter
        while True:
            self._go.acquire()
            if self._closed:
                return
            if clock() - self._started > self.late:  # woken late: leave it to the tick
                continue
            try:
                job = self._jobs.pop()
            except IndexError:  # the tick took it back
                continue
            try:
                result = self._step(*job)
            except Exception:  # the tick computes it again and raises it there
                job, result = _FAILED, None
            self._result = (job, result)
            self._done.release()

    def submit(self, row: Sequence[float], q0: list[float], qd0: list[float]) -> None:
        """The next job: ``step(row, q0, q̇0)``, computed on the worker once :meth:`start`
        wakes it (the loop does so right before it steps the plant: woken earlier, the
        worker would take Python's GIL whenever the loop calls into MuJoCo, and hold it for
        the whole step while the loop waits)."""
        if self._pending:  # (not taken: drop it)
            self.take((), [], [])
        self._jobs.append((row, q0, qd0))
        self._pending = True

    def start(self) -> None:
        """Wake the worker for the submitted job (none: it finds nothing and sleeps again).
        A worker that wakes more than ``late`` [s] after this leaves the job to the tick: it
        would still hold the GIL when the plant's step returns, and the loop would wait."""
        self._started = time.perf_counter()
        if self._go.locked():  # (unlocked: the worker has not woken for the last one yet)
            self._go.release()

    def take(
        self, row: Sequence[float], q0: list[float], qd0: list[float]
    ) -> tuple[ClikStep | None] | None:
        """The step computed ahead for exactly these inputs (the same objects), as a 1-tuple
        (its value None: a limit clips, the general path runs), or None: nothing usable was
        computed ahead, the caller computes it."""
        if not self._pending:
            return None
        self._pending = False
        jobs = self._jobs
        if jobs:  # (the usual case, the worker has it, raises nothing)
            try:
                jobs.pop()  # not picked up yet: taken back
                self.misses += 1
                return None
            except IndexError:  # (picked up in between)
                pass
        self._done.acquire()  # the worker has it: wait for it
        (row_, q0_, qd0_), result = self._result  # type: ignore[misc]
        self._result = None
        if row_ is row and q0_ is q0 and qd0_ is qd0:
            self.hits += 1
            return (result,)
        self.misses += 1
        return None

    def close(self) -> None:
        """Wait for a job in flight and stop the worker."""
        if self._closed:
            return
        if self._pending:
            self.take((), [], [])
        self._closed = True
        if self._go.locked():
            self._go.release()
        self._thread.join()


def worth_computing_ahead() -> bool:
    """Whether a second thread can help here: at least two cores this process may run on,
    one of them free by the 1-minute load average (below ``cores - 0.5``: this process
    counts one), and not a pool's worker process (pool workers already use the cores).

    On a busy machine the worker waits for a core, and once it runs it holds the GIL the
    loop needs when the plant's step returns: the door loop ran 10-30 % slower with it at
    load 5-10 on 2 cores (``benchmarks/bench_control.py`` measures both)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # (no sched_getaffinity on this platform)
        cores = os.cpu_count() or 1
    if cores < 2 or multiprocessing.parent_process() is not None:
        return False
    try:
        return os.getloadavg()[0] < cores - 0.5
    except OSError:  # (no load average here)
        return True
