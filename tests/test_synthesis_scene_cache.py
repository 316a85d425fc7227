"""The reproduced-scene cache: a hit gives the very arrays a fresh reproduction gives; any
change of an input is a new key; a damaged entry is recomputed; ``off`` disables it."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from flexauto.synthesis import SynthesisTask, scene_cache
from flexauto.synthesis.task import scenes_dir


def _same_task(a: SynthesisTask, b: SynthesisTask) -> None:
    for name in ("t", "position", "quaternion"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.grip is None) == (b.grip is None)
    if a.grip is not None:
        assert np.array_equal(a.grip, b.grip)
    assert a.source == b.source


def test_a_hit_equals_a_fresh_reproduction(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    fresh = SynthesisTask.from_scene("door")
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path / "cache"))
    cold = SynthesisTask.from_scene("door")
    stored = list((tmp_path / "cache").glob("scene-*.npz"))
    assert len(stored) == 1
    warm = SynthesisTask.from_scene("door")
    _same_task(fresh, cold)
    _same_task(fresh, warm)


def test_a_damaged_entry_is_recomputed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    first = SynthesisTask.from_scene("door")
    (entry,) = tmp_path.glob("scene-*.npz")
    entry.write_bytes(b"not an npz")
    key = entry.name[len("scene-") : -len(".npz")]
    assert scene_cache.load(key) is None
    again = SynthesisTask.from_scene("door")
    _same_task(first, again)
    assert scene_cache.load(key) is not None  # rewritten


def test_inputs_change_the_key(tmp_path: Path) -> None:
    folder = tmp_path / "door"
    shutil.copytree(scenes_dir() / "door" / "demos", folder / "demos")
    shutil.copy(scenes_dir() / "door" / "frames.json", folder / "frames.json")
    key = scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=200")
    assert key == scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=200")
    assert key != scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=100")
    demo = sorted((folder / "demos").iterdir())[0]
    demo.write_bytes(demo.read_bytes() + b"\n")
    assert key != scene_cache.scene_key(folder / "demos", folder / "frames.json", "samples=200")


def test_off_disables_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", "off")
    assert scene_cache.cache_dir() is None
    value = scene_cache.Reproduced(np.zeros(2), np.zeros((2, 3)), np.ones((2, 4)), None, 1)
    scene_cache.store("k", value)  # nothing written, nothing raised
    assert scene_cache.load("k") is None
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    scene_cache.store("k", value)
    got = scene_cache.load("k")
    assert got is not None and got.n_demos == 1 and got.grip is None
    assert np.array_equal(got.quaternion, value.quaternion)


def test_learns_warnings_round_trip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FLEXAUTO_CACHE", str(tmp_path))
    notes = ("frame place moved relative to frame pick in only 3 of 6 directions", "EM capped")
    value = scene_cache.Reproduced(np.zeros(2), np.zeros((2, 3)), np.ones((2, 4)), None, 9, notes)
    scene_cache.store("k", value)
    got = scene_cache.load("k")
    assert got is not None and got.notes == notes
    scene_cache.store("bare", value._replace(notes=()))
    bare = scene_cache.load("bare")
    assert bare is not None and bare.notes == ()
