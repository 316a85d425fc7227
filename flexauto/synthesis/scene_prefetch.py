"""Learn a shipped scene's task in a second process while the command starts up.

On an empty cache ``synthesize --scene NAME`` first learns the scene's TP-GMM from its
demonstrations and reproduces the task (:meth:`SynthesisTask.from_scene`: for the door about
0.6 s of CPU, most of it the held-out choice of the component count), and only then needs
the heavy libraries of the stages (MuJoCo, pinocchio, toppra, matplotlib: about 1 s of CPU to
import). Neither needs the other, so :func:`prefetch_scene` forks a child that runs
``from_scene`` -- which stores the reproduced task in the scene cache
(:mod:`flexauto.synthesis.scene_cache`) -- while the parent imports; the parent then waits
for the child and calls ``from_scene`` itself, which reads the cache. The work is the same,
done on the second core; the result is the cached one, identical to learning in the parent
(the warm path). When the child fails, cannot fork, or there is no cache (``FLEXAUTO_CACHE=off``),
the parent's own ``from_scene`` does everything as before and raises any error itself.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable

from flexauto.synthesis import scene_cache

__all__ = ["prefetch_scene"]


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
    from flexauto.synthesis.task import SynthesisTask

    try:
        sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (the child exits next)
        SynthesisTask.from_scene(name)
    except BaseException:  # the parent repeats the work and reports
        os._exit(1)
    os._exit(0)
