"""The IK seed of an assembly, read from its own modules' content (:func:`twin_seed`).

The kinematic stage draws its IK seed table from a seed; friction twins
(:mod:`flexauto.synthesis.twins`) must share it, so that their kinematic + static and
collision outcomes are one outcome the search can share. :func:`twin_seed` is the seed of the
assembly's string with every module named by its content (:func:`~flexauto.synthesis.twins.
twin_key`: names and friction left out, mesh files by file name) instead of its name. It
reads nothing but the assembly's own modules: not which other modules of the database are
twins. (It was the seed of the first relabelling among the database's twins, so changing
PB21's speed limit in a database changed the kinematic verdicts of assemblies without PB21,
``1,23,4,22,5,29,101,pen`` on the door from "not reached" to feasible, and ``check`` over
one database could differ from synthesis over another.) A module's content is named by the
shipped libraries (:func:`content_name`: the fragments, then each shipped set's own
database, read once per process as they are needed), the k-th module of a content in the
assembly by that content's k-th module there, so every shipped assembly keeps the seed it
had; content the shipped data lack is named by a digest.
"""

from __future__ import annotations

import functools
import hashlib
import weakref
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from flexauto.errors import FlexautoError
from flexauto.modules.data import ModuleData
from flexauto.modules.library import ModuleLibrary
from flexauto.paths import data_dir
from flexauto.synthesis.candidate import candidate_seed

__all__ = ["content_name", "twin_seed"]


def twin_seed(names: Sequence[str], library: ModuleLibrary) -> int:
    """The IK seed-table seed of the assembly ``names`` (modules of ``library``): that of its
    string with each module named by its content (:func:`content_name`; the k-th module of a
    content in the assembly by the content's k-th name). Twins share it, and it depends on
    nothing but the assembly's modules' data: not on the other modules of ``library``."""
    counts: dict[int, int] = {}
    out = []
    for n in names:
        content, shipped = _content(library[n])
        k = counts[content] = counts.get(content, -1) + 1
        out.append(shipped[min(k, len(shipped) - 1)])
    return candidate_seed(",".join(out))


_CONTENTS: dict[tuple[object, ...], int] = {}  # a number for each content seen
_KEYS: weakref.WeakKeyDictionary[ModuleData, tuple[int, list[str]]] = weakref.WeakKeyDictionary()


def _content(module: ModuleData) -> tuple[int, list[str]]:
    """The number of ``module``'s content (:func:`twin_key` with mesh files named by file
    name: where a library lies does not matter) and its names (:func:`content_name`), once
    per module object."""
    held = _KEYS.get(module)
    if held is None:
        key = _key(module)
        number = _CONTENTS.setdefault(key, len(_CONTENTS))
        names = _SHIPPED.get(key)
        if names is None:
            names = ["~" + hashlib.blake2b(repr(key).encode(), digest_size=8).hexdigest()]
        held = _KEYS[module] = (number, names)
    return held


def _key(module: ModuleData) -> tuple[object, ...]:
    from flexauto.synthesis.twins import twin_key  # (twins re-exports this module's names)

    return tuple(_without_folders(v) for v in twin_key(module))


def _without_folders(x: object) -> object:
    if isinstance(x, tuple):
        return tuple(_without_folders(v) for v in x)
    return x.name if isinstance(x, Path) else x


class _Shipped:
    """The shipped libraries' modules by content, read one library at a time as asked."""

    def __init__(self) -> None:
        self.names: dict[tuple[object, ...], list[str]] = {}  # content -> names, library order
        self._left: Iterator[Callable[[], ModuleLibrary]] | None = None

    def get(self, key: tuple[object, ...]) -> list[str] | None:
        if self._left is None:
            self._left = iter(_shipped_libraries())
        while key not in self.names:
            load = next(self._left, None)
            if load is None:
                return None
            try:
                library = load()
            except FlexautoError:  # a shipped set's database that is not installed
                continue
            found: dict[tuple[object, ...], list[str]] = {}
            for name, module in library.modules.items():
                found.setdefault(_key(module), []).append(name)
            for k, v in found.items():
                self.names.setdefault(k, v)  # an earlier library names a content first
        return self.names[key]


def _shipped_libraries() -> list[Callable[[], ModuleLibrary]]:
    """The shipped fragments, then each shipped set's own library as the set reads it (its
    tools mounted), sets in file-name order."""
    from flexauto.modules.inventory import inventory_library, read_set_toml

    folder = data_dir("modules_xml")
    out: list[Callable[[], ModuleLibrary]] = [lambda: ModuleLibrary.from_folder(folder)]
    for path in sorted((folder / "sets").glob("*.toml")):
        try:
            own = "library" in read_set_toml(path)
        except FlexautoError:
            continue
        if own:
            out.append(functools.partial(inventory_library, path))
    return out


_SHIPPED = _Shipped()


def content_name(module: ModuleData, k: int = 0) -> str:
    """The name of ``module``'s content (:func:`twin_key`, mesh files by file name) in a seed
    string: the ``k``-th module of that content in the shipped libraries (the last when they
    hold fewer), or ``~`` and a digest of the content when they hold none."""
    names = _content(module)[1]
    return names[min(k, len(names) - 1)]
