"""Learn a shipped scene's task in a second process while the command starts up.

On an empty cache ``synthesize --scene NAME`` first learns the scene's TP-GMM from its
demonstrations and reproduces the task (:meth:`SynthesisTask.from_scene`: for the door about
0.6 s of CPU, most of it the held-out choice of the component count), and only then needs
the heavy libraries of the stages (MuJoCo, pinocchio, toppra, scipy: about 0.7 s of CPU to
import). Neither needs the other, so :func:`prefetch_scene` forks a child that runs
``from_scene`` -- which stores the reproduced task in the scene cache
(:mod:`flexauto.synthesis.scene_cache`) -- while the parent imports; the parent then waits
for the child and calls ``from_scene`` itself, which reads the cache. The work is the same,
done on the second core; the result is the cached one, identical to learning in the parent
(the warm path). When the child fails, cannot fork, or there is no cache (``FLEXAUTO_CACHE=off``),
the parent's own ``from_scene`` does everything as before and raises any error itself.

Most of the learning is the held-out choice of the component count: every candidate count
fitted without each of three demonstrations (:func:`flexauto.pbd.selection.select_components`).
The child computes those folds in parallel (:func:`fork_map`: one fold here, each other in a
forked grandchild), so the learning takes both cores while the parent imports; each fold is
fitted as it would be in one process, so the task is the same.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from flexauto.synthesis import scene_cache

__all__ = ["fork_map", "prefetch_scene"]

T = TypeVar("T")


def prefetch_scene(name: str) -> Callable[[], None]:
    """Start reproducing scene ``name``'s task in a child process.

    Returns:
        A function that waits for the child (call it before ``SynthesisTask.from_scene``);
        a no-op where nothing was started (no cache, no ``fork``, the task is ready already:
        cached, or the scene ships its ``traj.npz``).
    """
    from flexauto.synthesis.task import scene_task_cached, scenes_dir

    if scene_cache.cache_dir() is None or "fork" not in multiprocessing.get_all_start_methods():
        return _nothing
    if not (scenes_dir() / name / "task.toml").is_file() or scene_task_cached(name):
        return _nothing  # an unknown scene's error comes from the parent, in order
    try:
        child = multiprocessing.get_context("fork").Process(
            target=_learn, args=(name,), name=f"flexauto-scene-{name}", daemon=True
        )
        child.start()
    except OSError:
        return _nothing
    return child.join


def _nothing() -> None:
    return None


def _learn(name: str) -> None:
    """In the child: reproduce the task (``from_scene`` stores it in the cache); any error is
    left to the parent, which repeats the work and reports it."""
    from flexauto.pbd.selection import folds_mapped_by
    from flexauto.synthesis.task import SynthesisTask

    try:
        sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (the child exits next)
        with folds_mapped_by(fork_map):
            SynthesisTask.from_scene(name)
    except BaseException:  # the parent repeats the work and reports
        os._exit(1)
    os._exit(0)


def fork_map(fn: Callable[[Any], T], items: Sequence[Any]) -> list[T]:
    """``[fn(x) for x in items]``: the first item here, each other in a forked process.

    A child sends its result back pickled; where forking fails or a child fails, that item
    is computed here (an error then comes from here). Used in processes that
    :mod:`multiprocessing` does not let have children (its daemonic ones), hence ``os.fork``.
    When an item raises here, the children still running are killed and every child is
    waited for before the error leaves (no zombie, no open pipe).
    """
    if len(items) < 2 or not hasattr(os, "fork"):
        return [fn(x) for x in items]
    jobs: list[tuple[int, int] | None] = []
    try:
        for x in items[1:]:
            jobs.append(_fork(fn, x))
        out = [fn(items[0])]
        for i, x in enumerate(items[1:]):
            job, jobs[i] = jobs[i], None  # (_collect waits for it, whatever happens)
            got = _collect(job)
            out.append(fn(x) if got is None else got[0])
        return out
    finally:
        for job in jobs:
            if job is not None:
                _abandon(job)


def _fork(fn: Callable[[Any], Any], x: Any) -> tuple[int, int] | None:
    """Start ``fn(x)`` in a forked child: (pid, read end of its pipe), None if it cannot."""
    try:
        r, w = os.pipe()
    except OSError:
        return None
    try:
        pid = os.fork()
    except OSError:
        os.close(r)
        os.close(w)
        return None
    if pid == 0:  # the child: never returns
        code = 1
        try:
            os.close(r)
            data = pickle.dumps((fn(x),), protocol=pickle.HIGHEST_PROTOCOL)
            with os.fdopen(w, "wb") as fh:
                fh.write(data)
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def _abandon(job: tuple[int, int]) -> None:
    """Kill the child of ``job`` (if it still runs), close its pipe and wait for it."""
    pid, r = job
    with contextlib.suppress(OSError):  # (it has ended already)
        os.kill(pid, signal.SIGKILL)
    os.close(r)
    with contextlib.suppress(ChildProcessError):  # (waited for elsewhere)
        os.waitpid(pid, 0)


def _collect(job: tuple[int, int] | None) -> tuple[Any] | None:
    """The child's result as a 1-tuple, or None when it failed."""
    if job is None:
        return None
    pid, r = job
    try:
        with os.fdopen(r, "rb") as fh:
            data = fh.read()
    finally:  # (a read cut short closes the pipe: the child then ends)
        _, status = os.waitpid(pid, 0)
    if status != 0 or not data:
        return None
    try:
        got = pickle.loads(data)
    except Exception:
        return None
    return got if isinstance(got, tuple) and len(got) == 1 else None
