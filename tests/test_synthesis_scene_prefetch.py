"""Learning a scene's task in a forked child while the command imports: the parent then reads
the very arrays learning in-process gives; with no cache (or an unknown scene) nothing is
started and the parent does the work (and reports its errors) itself."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexauto.errors import SynthesisError
from flexauto.synthesis import SynthesisTask, task
from flexauto.synthesis.scene_prefetch import _nothing, prefetch_scene


def test_the_parent_reads_what_the_child_learned(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    fresh = SynthesisTask.from_scene("door")
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    wait = prefetch_scene("door")
    assert wait is not _nothing
    wait()
    assert len(list(tmp_path.glob("scene-*.npz"))) == 1
    assert task.scene_task_cached("door")
    assert prefetch_scene("door") is _nothing  # warm: nothing to learn, no child

    def no_learning(*args: object) -> None:
        raise AssertionError("the parent learned again")

    monkeypatch.setattr(task, "_reproduce_scene", no_learning)
    got = SynthesisTask.from_scene("door")
    for name in ("t", "position", "quaternion"):
        assert np.array_equal(getattr(got, name), getattr(fresh, name)), name
    assert got.source == fresh.source


def test_nothing_starts_without_a_cache_or_for_an_unknown_scene(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    assert prefetch_scene("door") is _nothing
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    assert not task.scene_task_cached("door")
    assert prefetch_scene("no_such_scene") is _nothing
    with pytest.raises(SynthesisError, match="no_such_scene"):  # the parent's own error
        SynthesisTask.from_scene("no_such_scene")


def test_a_failing_child_leaves_the_work_to_the_parent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    real = task._reproduce_scene

    def broken(*args: object) -> None:
        raise SynthesisError("scene 'door': cannot reproduce its trajectory: broken")

    monkeypatch.setattr(task, "_reproduce_scene", broken)
    prefetch_scene("door")()  # the forked child sees the broken function and fails
    assert not list(tmp_path.glob("scene-*.npz"))
    with pytest.raises(SynthesisError, match="broken"):  # the parent reports it itself
        SynthesisTask.from_scene("door")
    monkeypatch.setattr(task, "_reproduce_scene", real)
    assert SynthesisTask.from_scene("door").n_steps == 200


def test_fork_map_computes_in_children_and_falls_back_here() -> None:
    import os

    from flexauto.synthesis.scene_prefetch import fork_map

    parent = os.getpid()
    assert fork_map(lambda x: (x * x, os.getpid() == parent), [1, 2, 3]) == [
        (1, True), (4, False), (9, False),
    ]  # fmt: skip

    def only_here(x: int) -> int:
        if os.getpid() != parent:
            raise RuntimeError("fails in a child")
        return -x

    assert fork_map(only_here, [1, 2, 3]) == [-1, -2, -3]  # the children's items, redone here
    with pytest.raises(ZeroDivisionError):  # an error of the work itself comes from here
        fork_map(lambda x: 1 // x, [1, 0])
    assert fork_map(str, []) == [] and fork_map(str, [5]) == ["5"]


def test_fork_map_leaves_no_child_when_an_item_fails_here(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """An item that raises in the calling process: the children still running are killed
    and waited for before the error leaves (no zombie, no open pipe)."""
    import os
    import time

    import flexauto.synthesis.scene_prefetch as prefetch

    parent = os.getpid()
    pids: list[int] = []
    fork = os.fork

    def recorded_fork() -> int:
        pid = fork()
        if pid:
            pids.append(pid)
        return pid

    monkeypatch.setattr(prefetch.os, "fork", recorded_fork)

    def slow_there(x: int) -> int:
        if os.getpid() == parent:
            raise ValueError(f"item {x} fails here")
        time.sleep(30.0)  # (a child still running when the parent's item fails)
        return x

    fds = len(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else None
    t0 = time.monotonic()
    with pytest.raises(ValueError, match="item 0 fails here"):
        prefetch.fork_map(slow_there, [0, 1, 2])
    assert time.monotonic() - t0 < 10.0 and len(pids) == 2  # killed, not waited out
    for pid in pids:
        with pytest.raises(ChildProcessError):  # waited for already: not even a zombie
            os.waitpid(pid, os.WNOHANG)
    if fds is not None:
        assert len(os.listdir("/proc/self/fd")) == fds  # the pipes are closed
