"""A content-addressed cache of the trajectories reproduced for shipped scenes.

:meth:`SynthesisTask.from_scene <flexauto.synthesis.task.SynthesisTask.from_scene>` learns a
TP-GMM from a scene's demonstrations and reproduces the trajectory for its ``frames.json``
(seconds of CPU time on pick-and-place, most of ``flexauto synthesize --scene``). The
result depends only on those files and on the trajectory generator's code, so it is stored
under a key hashed from exactly these: every file of the demonstrations folder, the frames
file, the reproduction's settings, the source of ``flexauto/pbd``, ``flexauto/demos``,
``geometry.py``, ``files.py``, ``task_toml.py`` and ``synthesis/task.py`` (the reproduction's
call), and the numpy and scipy versions. A changed byte in any of them is a new key; a
missing, unreadable or malformed entry is recomputed. The arrays round-trip bit-exactly
through ``.npz``. The code is read once per process (:func:`_code_digest`): a result is keyed
by the code that computed it even when a file is edited while the process runs.

The task models ``flexauto demo`` learns from a scene's demonstrations (fit and
leave-one-out check, :func:`flexauto.pipeline.learning.learn_scene`) are stored the same way
(:func:`model_key`, ``model-<key>.npz`` as :meth:`TaskModel.save
<flexauto.pbd.model.TaskModel.save>` writes it), keyed by the demonstrations folder, the
learning settings and code (``pipeline/learning.py`` too) and the versions.

Location: ``$FLEXAUTO_CACHE`` if set (``off`` disables the cache), else
``$XDG_CACHE_HOME/flexauto`` or ``~/.cache/flexauto``.
"""

from __future__ import annotations

import functools
import hashlib
import io
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np

FORMAT = 2  # bump when the stored arrays change meaning (2: the model's notes)
_CODE = ("pbd", "demos", "geometry.py", "files.py", "task_toml.py")
_PACKAGE = Path(__file__).resolve().parent.parent  # flexauto/


class Reproduced(NamedTuple):
    """A reproduced scene trajectory: times [s], positions [m], unit quaternions (w, x, y, z),
    optional gripper command, how many demonstrations it was learned from, and the warnings
    ``flexauto learn`` gives about that model (:attr:`TaskModel.notes
    <flexauto.pbd.model.TaskModel.notes>`)."""

    t: np.ndarray  # (T,)
    position: np.ndarray  # (T, 3)
    quaternion: np.ndarray  # (T, 4)
    grip: np.ndarray | None  # (T,)
    n_demos: int
    notes: tuple[str, ...] = ()


def cache_dir() -> Path | None:
    """The cache folder, or ``None`` when ``FLEXAUTO_CACHE=off``."""
    env = os.environ.get("FLEXAUTO_CACHE")
    if env is not None:
        return None if env.strip().lower() in ("off", "0", "") else Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flexauto"


def _hash_tree(h: hashlib._Hash, root: Path, label: str) -> None:
    files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]
    for p in files:
        if p.suffix == ".pyc" or "__pycache__" in p.parts:
            continue
        h.update(f"{label}/{p.relative_to(root) if root.is_dir() else p.name}\0".encode())
        h.update(p.read_bytes())
        h.update(b"\0")


def _key(inputs: tuple[tuple[Path, str], ...], settings: str, code: tuple[str, ...]) -> str:
    """Hex digest of the input files, the settings, the code files and the versions.

    Raises:
        OSError: An input file cannot be read (the caller then skips the cache).
    """
    import scipy

    versions = f"numpy {np.__version__}; scipy {scipy.__version__}"
    h = hashlib.sha256(f"format {FORMAT}; {versions}; {settings}\0".encode())
    for path, label in inputs:
        _hash_tree(h, path, label)
    h.update(_code_digest(_PACKAGE, code).encode())
    return h.hexdigest()


@functools.cache
def _code_digest(package: Path, code: tuple[str, ...]) -> str:
    """Hex digest of the files and folders ``code`` under ``package``, read at the first call
    of the process and remembered.

    The code that computes a result is the code the process imported when it started. Read
    anew for every key, a file edited while a long run goes on (``flexauto demo`` learns one
    scene after another; a shared checkout, an upgrade) would key a result of the old code
    under the new code's bytes, and every later run would load that stale result.

    Raises:
        OSError: A code file cannot be read (not remembered: the next call reads again).
    """
    h = hashlib.sha256()
    for name in code:
        _hash_tree(h, package / name, name)
    return h.hexdigest()


def scene_key(demos: Path, frames: Path, settings: str) -> str:
    """The cache key of one reproduction (hex digest of its inputs and the generator code).

    Raises:
        OSError: An input file cannot be read (the caller then skips the cache).
    """
    return _key(((demos, "demos"), (frames, "frames")), settings, (*_CODE, "synthesis/task.py"))


def model_key(demos: Path, settings: str) -> str:
    """The cache key of a task model learned from the demonstrations folder ``demos`` (hex
    digest of its files, ``settings`` and the learning code, the pipeline's included).

    Raises:
        OSError: An input file cannot be read (the caller then skips the cache).
    """
    return _key(((demos, "demos"),), f"model; {settings}", (*_CODE, "pipeline/learning.py"))


def model_path(key: str) -> Path | None:
    """Where the task model of ``key`` is stored (``model-<key>.npz``, written by
    :meth:`TaskModel.save <flexauto.pbd.model.TaskModel.save>`), or ``None`` when the cache
    is off. The caller reads it (a missing or malformed file is a miss) and writes it."""
    folder = cache_dir()
    return None if folder is None else folder / f"model-{key}.npz"


def load(key: str) -> Reproduced | None:
    """The stored reproduction of ``key``, or ``None`` (absent, unreadable or malformed)."""
    folder = cache_dir()
    if folder is None:
        return None
    try:
        with np.load(folder / f"scene-{key}.npz", allow_pickle=False) as z:
            t, p, q = (np.array(z[k], dtype=float) for k in ("t", "position", "quaternion"))
            grip = np.array(z["grip"], dtype=float) if "grip" in z.files else None
            n = int(z["n_demos"])
            notes = tuple(str(x) for x in z["notes"].tolist()) if "notes" in z.files else ()
    except (OSError, KeyError, ValueError, TypeError):
        return None
    n_steps = t.shape[0] if t.ndim == 1 else -1
    if (
        p.shape != (n_steps, 3)
        or q.shape != (n_steps, 4)
        or (grip is not None and grip.shape != (n_steps,))
    ):
        return None
    return Reproduced(t, p, q, grip, n, notes)


def store(key: str, value: Reproduced) -> None:
    """Store ``value`` under ``key`` (atomically; a read-only cache is silently skipped)."""
    folder = cache_dir()
    if folder is None:
        return
    arrays = {"t": value.t, "position": value.position, "quaternion": value.quaternion,
              "n_demos": np.array(value.n_demos)}  # fmt: skip
    if value.grip is not None:
        arrays["grip"] = np.asarray(value.grip, dtype=float)
    if value.notes:
        arrays["notes"] = np.array(value.notes, dtype=str)
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".scene-{key}.{os.getpid()}.tmp"
        tmp.write_bytes(buf.getvalue())
        os.replace(tmp, folder / f"scene-{key}.npz")
    except OSError:
        return
