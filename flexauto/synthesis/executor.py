"""Executors: where the expensive stages of each candidate run.

Every expensive stage is a pure function of (candidate, task), so candidates are evaluated
independently: in this process (``workers=1``), in a local process pool (the default) or on a
Ray cluster (``executor="ray"``, the optional ``ray`` extra). Each returns results in input
order and keeps at most a few candidates per worker in flight, so a long candidate stream
runs in bounded memory; the results are identical whatever the executor.
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ProcessPoolExecutor
from typing import Any

from flexauto.errors import SynthesisError

__all__ = ["MAX_WORKERS", "LocalExecutor", "RayExecutor", "SerialExecutor", "check_workers",
           "make_executor"]  # fmt: skip

MAX_WORKERS = 1024  # most processes --workers asks for

Work = Callable[[Any, Any], Any]
_IN_FLIGHT_PER_WORKER = 4
_worker_context: Any = None


def _init_worker(context: Any) -> None:
    global _worker_context
    _worker_context = context


def _run_in_worker(fn: Work, item: Any) -> Any:
    return fn(_worker_context, item)


class SerialExecutor:
    """Everything in this process (``--workers 1``)."""

    workers = 1

    def map(self, fn: Work, context: Any, items: Iterable[Any]) -> Iterator[Any]:
        """``fn(context, item)`` for each item, in order."""
        for item in items:
            yield fn(context, item)

    def __repr__(self) -> str:
        return "SerialExecutor()"


class LocalExecutor:
    """A local process pool; the context is sent once per worker.

    Args:
        workers: Processes (default: the number of cores).
    """

    def __init__(self, workers: int | None = None) -> None:
        check_workers(workers)
        self.workers = workers or os.cpu_count() or 1

    def map(self, fn: Work, context: Any, items: Iterable[Any]) -> Iterator[Any]:
        """``fn(context, item)`` for each item, in input order, at most a few in flight."""
        limit = _IN_FLIGHT_PER_WORKER * self.workers
        with ProcessPoolExecutor(
            self.workers, initializer=_init_worker, initargs=(context,)
        ) as pool:
            pending: deque[Future[Any]] = deque()
            for item in items:
                pending.append(pool.submit(_run_in_worker, fn, item))
                if len(pending) >= limit:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()

    def __repr__(self) -> str:
        return f"LocalExecutor(workers={self.workers})"


class RayExecutor:
    """Ray tasks on a local or remote cluster (imported only when used).

    Args:
        address: Cluster address (``ray.init(address=...)``); None starts a local instance.
        workers: CPUs of a local instance (None: all).

    Raises:
        SynthesisError: Ray is not installed.
    """

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise SynthesisError(
                "--executor ray needs Ray, which is not installed; "
                "install the extra with `pip install flexauto[ray]` or use --executor local"
            ) from None
        self._ray = ray
        if not ray.is_initialized():
            if address:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        self.workers = int(ray.cluster_resources().get("CPU", 1))

    def map(self, fn: Work, context: Any, items: Iterable[Any]) -> Iterator[Any]:
        """``fn(context, item)`` for each item as Ray tasks, in input order."""
        ray = self._ray
        remote = ray.remote(fn)
        ctx_ref = ray.put(context)
        limit = _IN_FLIGHT_PER_WORKER * self.workers
        pending: deque[Any] = deque()
        for item in items:
            pending.append(remote.remote(ctx_ref, item))
            if len(pending) >= limit:
                yield ray.get(pending.popleft())
        while pending:
            yield ray.get(pending.popleft())

    def __repr__(self) -> str:
        return f"RayExecutor(cpus={self.workers})"


def check_workers(workers: int | None) -> None:
    """``--workers``: omitted (None, all cores) or 1..``MAX_WORKERS``; 0 and -1 are refused alike.

    Raises:
        SynthesisError: Out of range, naming the value and the accepted range.
    """
    if workers is not None and (isinstance(workers, bool) or not 1 <= workers <= MAX_WORKERS):
        raise SynthesisError(
            f"--workers {workers}: out of range; accepted 1..{MAX_WORKERS}, or leave it out for "
            "one process per core"
        )


def make_executor(
    kind: str = "local", workers: int | None = None, address: str | None = None
) -> SerialExecutor | LocalExecutor | RayExecutor:
    """The executor for ``--executor`` / ``--workers`` / ``--address``.

    Raises:
        SynthesisError: Unknown kind, ``workers`` out of range, or Ray missing.
    """
    check_workers(workers)
    if kind == "local":
        return SerialExecutor() if workers == 1 else LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(address, workers)
    raise SynthesisError(f"--executor {kind!r}; choose 'local' or 'ray'")
