"""Outputs prepared, then committed: a failing command leaves ``--out`` as it was.

A command opens a :class:`StagedOutput` for its ``--out`` before it does any work. That
checks the target (a folder, or a file, where one is asked for; not under a file; in a
writable place) and creates a hidden staging folder next to it. The command writes
everything into the staging folder; :meth:`StagedOutput.commit` moves the results into place
only when the command succeeded, and the staging folder is removed whatever happened::

    with StagedOutput.folder(args.out) as out:   # out.path: the folder to write into
        write_everything(out.path)
    # here args.out holds the results; on an exception it is unchanged
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from types import TracebackType
from typing import Literal

from flexauto.errors import FlexautoError

__all__ = ["OutputError", "StagedOutput", "check_target"]


_TEXT_SUFFIXES = {".md", ".json", ".xml", ".urdf", ".txt", ".toml", ".csv"}


class OutputError(FlexautoError):
    """An output path cannot be written (a file where a folder is asked for, not writable)."""


def _anchor(path: Path, option: str) -> Path:
    """The nearest existing folder above ``path``: where its staging folder goes."""
    for parent in (path.parent, *path.parent.parents):
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise OutputError(
                    f"{option} {path}: {parent} is a file, so no folder can be made under it"
                )
            if not os.access(parent, os.W_OK | os.X_OK):
                raise OutputError(f"{option} {path}: cannot write in {parent} (permission denied)")
            return parent
    raise OutputError(f"{option} {path}: no existing folder above it")  # pragma: no cover


def check_target(path: Path | str, kind: Literal["folder", "file"], option: str = "--out") -> Path:
    """Check that ``path`` can become the output folder or file; returns its anchor folder.

    Raises:
        OutputError: ``path`` is a file where a folder is asked for (or the other way round),
            lies under a file, or its nearest existing folder is not writable.
    """
    path = Path(path)
    if path.is_symlink() and not path.exists():
        raise OutputError(f"{option} {path}: a dangling symbolic link")
    if path.exists():
        if kind == "folder" and not path.is_dir():
            raise OutputError(f"{option} {path}: is a file, expected a folder (or a new name)")
        if kind == "file" and path.is_dir():
            raise OutputError(f"{option} {path}: is a folder, expected a file name")
        if not os.access(path if kind == "folder" else path.parent, os.W_OK | os.X_OK):
            raise OutputError(f"{option} {path}: not writable (permission denied)")
    return _anchor(path, option)


def _probe(folder: Path, target: Path, option: str) -> None:
    """Create and remove a file in ``folder``: ``os.access`` says yes to root in ``/proc``.

    Raises:
        OutputError: No file can be created there.
    """
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.probe-", dir=folder)
    except OSError as exc:
        raise OutputError(f"{option} {target}: cannot write in {folder} ({exc.strerror})") from None
    os.close(fd)
    os.unlink(name)


def _move_into(src: Path, dest: Path, trash: Path) -> None:
    """Move ``src`` to ``dest``, replacing what is there (an old folder goes to ``trash``)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    if dest.is_dir() and not dest.is_symlink():
        if src.is_dir():
            for child in sorted(src.iterdir()):
                _move_into(child, dest / child.name, trash)
            return
        os.replace(dest, trash / f"{dest.name}.{len(os.listdir(trash))}")
    try:
        os.replace(src, dest)
    except OSError:  # another file system (a --rerun file elsewhere)
        shutil.move(str(src), str(dest))


class StagedOutput:
    """A staging folder for one command's outputs (see the module docstring)."""

    def __init__(
        self,
        targets: dict[Path, Literal["folder", "file"]],
        option: str,
        options: dict[Path, str] | None = None,
    ) -> None:
        named = {t: (options or {}).get(t, option) for t in targets}  # each target's option
        anchors = {t: check_target(t, kind, named[t]) for t, kind in targets.items()}
        self._targets = targets
        first = next(iter(targets))
        for t in list(targets)[1:]:  # e.g. --rerun elsewhere: fail now, not after --out moved
            if anchors[t] != anchors[first]:
                _probe(anchors[t], t, named[t])
        try:
            self._root = Path(
                tempfile.mkdtemp(prefix=f".{first.name}.staging-", dir=anchors[first])
            )
        except OSError as exc:
            raise OutputError(
                f"{option} {first}: cannot write in {anchors[first]} ({exc.strerror})"
            ) from None
        self._staged = {t: self._root / f"{i}_{t.name}" for i, t in enumerate(targets)}
        for t, kind in targets.items():
            if kind == "folder":
                self._staged[t].mkdir()
        self.committed = False

    @classmethod
    def folder(cls, path: Path | str, option: str = "--out") -> StagedOutput:
        """Stage an output folder; write into :attr:`path`."""
        return cls({Path(path): "folder"}, option)

    @classmethod
    def files(
        cls, *paths: Path | str | None, option: str = "--out", options: dict[str, str] | None = None
    ) -> StagedOutput:
        """Stage output files (``None`` entries are skipped); write to :meth:`file` paths.

        ``options`` names the option of a path other than ``option`` (``{rrd: "--rerun"}``).
        """
        named = {Path(p): o for p, o in (options or {}).items()}
        return cls({Path(p): "file" for p in paths if p is not None}, option, named)

    @property
    def path(self) -> Path:
        """The staged folder (or file) of the first target."""
        return self._staged[next(iter(self._targets))]

    def file(self, target: Path | str) -> Path:
        """Where to write the output ``target`` (a staged target, or a file next to one).

        A name next to a staged file target (``model.png`` beside ``model.npz``) is staged
        too and committed beside it.
        """
        target = Path(target)
        if target in self._staged:
            return self._staged[target]
        for t in self._targets:
            if t.parent == target.parent:
                staged = self._root / f"{len(self._staged)}_{target.name}"
                self._targets = {**self._targets, target: "file"}
                self._staged[target] = staged
                return staged
        raise ValueError(f"{target} is not a staged output")  # pragma: no cover - a bug

    def final(self, staged: Path | str) -> Path:
        """The path a staged output will have once committed (for messages)."""
        staged = Path(staged)
        for target, where in self._staged.items():
            if staged == where or staged.is_relative_to(where):
                return target / staged.relative_to(where)
        return staged

    def _rebase_text(self) -> None:
        """In staged text outputs (reports, JSON, models), staging paths become final ones."""
        pairs: list[tuple[str, str]] = []
        for target, where in self._staged.items():
            for a, b in ((where, target), (where.resolve(), target.resolve())):
                pairs.append((str(a), str(b)))
        for f in self._root.rglob("*"):
            if f.suffix not in _TEXT_SUFFIXES or not f.is_file() or f.is_symlink():
                continue
            if f.stat().st_size > 16 * 2**20:
                continue
            text = f.read_text(errors="surrogateescape")
            new = text
            for old, final in pairs:
                new = new.replace(old, final)
            if new != text:
                f.write_text(new, errors="surrogateescape")

    def commit(self) -> None:
        """Move every staged output into place."""
        self._rebase_text()
        trash = self._root / ".replaced"
        trash.mkdir(exist_ok=True)
        for target, staged in self._staged.items():
            if staged.exists():
                _move_into(staged, target, trash)
        self.committed = True

    def discard(self) -> None:
        """Remove the staging folder (and the outputs it replaced)."""
        shutil.rmtree(self._root, ignore_errors=True)

    def __enter__(self) -> StagedOutput:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        try:
            if exc_type is None:
                self.commit()
        finally:
            self.discard()

    def __repr__(self) -> str:
        return f"StagedOutput({[str(t) for t in self._targets]}, staging={self._root})"
