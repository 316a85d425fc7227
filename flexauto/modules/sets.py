"""Module sets (``modules_xml/sets/<name>.toml``): which modules, how many, and the rules."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flexauto.errors import ModuleError
from flexauto.files import check_keys
from flexauto.modules.inventory import _library_path, inventory_library, read_set_toml
from flexauto.modules.library import ModuleLibrary, default_library_dir

__all__ = ["AssemblyRules", "ModuleSet"]

_KINDS = ("base", "joint", "link", "eef")

MAX_SET_SIZE = 32  # most physical modules of a set (and of one module)

# the keys of a set file (an inventory over a database is the same file)
_SET_KEYS = ("name", "description", "library", "repair_inertia", "end_effectors", "tools",
             "modules", "rules")  # fmt: skip


@dataclass(frozen=True)
class AssemblyRules:
    """Which module kinds may stand where in an assembly.

    Attributes:
        first: Kinds allowed as the first module.
        last: Kinds allowed as the last module.
        after_base: Kinds allowed right after the first module.
        before_eef: Kinds allowed right before the last module.
        no_adjacent: Pairs of kinds that may not follow each other (either order).
    """

    first: frozenset[str] = frozenset({"base"})
    last: frozenset[str] = frozenset({"eef"})
    after_base: frozenset[str] = frozenset({"joint"})
    before_eef: frozenset[str] = frozenset({"joint"})
    no_adjacent: frozenset[tuple[str, str]] = frozenset()

    @classmethod
    def from_dict(cls, raw: dict[str, Any], where: str, database: bool = False) -> AssemblyRules:
        """From the ``[rules]`` table of a set file.

        Args:
            raw: The table.
            where: The file, for messages.
            database: The set is an inventory over a module database: there the connectors
                decide what may carry the tool (a flange link, or a joint whose distal
                connector mates with it), so ``before_eef`` defaults to joints and links,
                where the paper's kit puts a joint before the tool.
        """

        def kinds(key: str, default: frozenset[str]) -> frozenset[str]:
            vals = raw.get(key)
            if vals is None:
                return default
            if not isinstance(vals, list) or [v for v in vals if v not in _KINDS]:
                raise ModuleError(f"{where}: rules.{key} = {vals!r}; kinds must be in {_KINDS}")
            return frozenset(vals)

        pairs = raw.get("no_adjacent", [])
        if not isinstance(pairs, list):
            raise ModuleError(f"{where}: rules.no_adjacent = {pairs!r} must be a list of pairs")
        for pair in pairs:
            if not isinstance(pair, list) or len(pair) != 2 or any(k not in _KINDS for k in pair):
                raise ModuleError(f"{where}: rules.no_adjacent entry {pair!r} must be two kinds")
        unknown = set(raw) - {"first", "last", "after_base", "before_eef", "no_adjacent"}
        if unknown:
            raise ModuleError(f"{where}: unknown rule(s) {sorted(unknown)}")
        d = cls()
        return cls(
            kinds("first", d.first),
            kinds("last", d.last),
            kinds("after_base", d.after_base),
            kinds("before_eef", frozenset({"joint", "link"}) if database else d.before_eef),
            frozenset((a, b) for a, b in pairs) | frozenset((b, a) for a, b in pairs),
        )


@dataclass(frozen=True)
class ModuleSet:
    """A box of physical modules and the rules for assembling them.

    Attributes:
        name: Set name.
        counts: Physical modules by name, the chosen end-effector included.
        library: Library the module names refer to.
        rules: Assembly rules.
        end_effector: The end-effector chosen for this set (None if the set names none).
        source: The set file.
    """

    name: str
    counts: dict[str, int]
    library: ModuleLibrary
    rules: AssemblyRules
    end_effector: str | None
    source: Path

    @classmethod
    def load(
        cls,
        name_or_path: str | Path,
        library: ModuleLibrary | None = None,
        ee: str | None = None,
        module_db: Path | str | None = None,
    ) -> ModuleSet:
        """Read a set by name (``lwa4p_paper``, ``improv_kit``) from the library's ``sets/``
        or from a path.

        A set that names its own ``library`` (a timor ``modules.json`` or a fragment folder,
        see :mod:`flexauto.modules.inventory`) is read over that library; ``module_db``
        replaces it (``--module-db PATH --inventory counts.toml``). Counts may name a module
        by its name or ID (``21``) or by a database's header name (``PB21``).

        Args:
            name_or_path: Set name or path of a set TOML file.
            library: Module library of a set that names none; default: ``modules_xml/``.
            ee: End-effector to close the chain (one of the set's ``end_effectors``).
            module_db: Database or folder that replaces the set's own library.

        Raises:
            ModuleError: The file is missing or invalid, names an unknown module (or one
                twice), or ``ee`` is not one of the set's end-effectors.
        """
        library = library or ModuleLibrary.from_folder()
        path = _set_file(name_or_path, library)
        raw = read_set_toml(path)
        _check_header(raw, path)
        where = (  # a database's modules counted in a file that names none: say how
            f"the library {library.root} (the file names no library; a set over a module "
            "database names it: library = PATH, or --module-db PATH)"
        )
        if "library" in raw or module_db is not None:  # an inventory over a database
            library = inventory_library(path, module_db)
            tools = " with the tools" if "tools" in raw else ""
            where = f"its library ({_library_path(raw, path, module_db)}{tools})"
        counts = _module_counts(raw, path, library)
        chosen = _chosen_end_effector(raw, path, library, ee, counts)
        if chosen is not None and chosen not in counts:
            counts[chosen] = 1
        _check_counts(counts, path, library, where)
        database = "library" in raw or module_db is not None
        rules = AssemblyRules.from_dict(raw.get("rules", {}), str(path), database)
        return cls(str(raw.get("name", path.stem)), counts, library, rules, chosen, path)

    @property
    def size(self) -> int:
        """Number of physical modules."""
        return sum(self.counts.values())

    def __repr__(self) -> str:
        parts = ", ".join(f"{n} x{c}" for n, c in self.counts.items() if c)
        return f"ModuleSet({self.name!r}: {parts})"


def _set_file(name_or_path: str | Path, library: ModuleLibrary) -> Path:
    """The set TOML: ``name_or_path`` itself, or ``sets/<name>.toml`` of the library.

    Raises:
        ModuleError: No such file (naming the known sets).
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        folder = library.root if library.root.is_dir() else default_library_dir()
        path = folder / "sets" / f"{name_or_path}.toml"
    if not path.is_file():
        sets = sorted(p.stem for p in (library.root / "sets").glob("*.toml"))
        raise ModuleError(f"module set {str(name_or_path)!r} not found at {path}; known: {sets}")
    return path


def _check_header(raw: dict[str, Any], path: Path) -> None:
    """The set file's keys, ``name`` / ``description`` and that it counts some module.

    Raises:
        ModuleError: An unknown key (a typo such as ``[moduls]`` or ``end_effector``), or a
            name or description that is not a string.
    """
    check_keys(raw, _SET_KEYS, str(path), ModuleError)
    for key in ("name", "description"):
        if key in raw and not isinstance(raw[key], str):
            raise ModuleError(f"{path}: {key} = {raw[key]!r} must be a string")


def _module_counts(raw: dict[str, Any], path: Path, library: ModuleLibrary) -> dict[str, int]:
    """The set's ``[modules]`` table: module key -> count (0..``MAX_SET_SIZE``).

    Raises:
        ModuleError: ``[modules]`` or ``[rules]`` is not a table, is missing or empty, a count
            is out of range, a module is unknown to the library or named twice.
    """
    counts: dict[str, int] = {}
    if not isinstance(raw.get("modules", {}), dict) or not isinstance(raw.get("rules", {}), dict):
        raise ModuleError(f"{path}: [modules] and [rules] must be tables")
    if not raw.get("modules"):
        raise ModuleError(
            f"{path}: no modules to count; accepted: a [modules] table of module name = count, "
            "e.g. base = 1"
        )
    for mname, count in raw.get("modules", {}).items():
        if not isinstance(count, int) or isinstance(count, bool) or not 0 <= count <= MAX_SET_SIZE:
            raise ModuleError(
                f"{path}: modules.{mname} = {count!r}: out of range; accepted a count "
                f"0..{MAX_SET_SIZE}"
            )
        key = library.resolve(str(mname))
        if key in counts:
            raise ModuleError(f"{path}: modules.{mname} names module {key!r} a second time")
        counts[key] = count
    return counts


def _chosen_end_effector(
    raw: dict[str, Any], path: Path, library: ModuleLibrary, ee: str | None, counts: dict[str, int]
) -> str | None:
    """``ee`` (resolved), else the set's first ``end_effectors`` entry, else None.

    Raises:
        ModuleError: ``end_effectors`` is not a list of names, or ``ee`` is not in the set.
    """
    ees_raw = raw.get("end_effectors", [])
    if not isinstance(ees_raw, list) or not all(isinstance(e, str) for e in ees_raw):
        raise ModuleError(f"{path}: end_effectors = {ees_raw!r} must be a list of names")
    ees = [library.resolve(e) for e in ees_raw]
    tools = sorted(k for k, m in library.modules.items() if m.kind == "eef")
    for given, key in zip(ees_raw, ees, strict=True):
        if key not in tools:
            what = "unknown module" if key not in library.modules else "no end-effector"
            raise ModuleError(
                f"{path}: end_effectors: {given!r} is {what} of the library {library.root}; "
                f"its end-effectors: {', '.join(tools)}"
            )
    given = ee
    if ee is not None:
        ee = library.resolve(ee) if ee else ee
    if ee is not None and ee not in ees and ee not in counts:
        raise ModuleError(f"{path}: end-effector {given!r} is not in this set; choose from {ees}")
    if ee is not None and ee not in tools:
        raise ModuleError(
            f"{path}: end-effector {given!r} is a {library.modules[ee].kind} module, not a "
            f"tool; choose from {ees}"
        )
    return ee if ee is not None else (ees[0] if ees else None)


def _check_counts(counts: dict[str, int], path: Path, library: ModuleLibrary, where: str) -> None:
    """Check that every counted module is in the library (``where``, for the message) and
    the set is small enough.

    Raises:
        ModuleError: An unknown module, a defective module in use, or more than
            ``MAX_SET_SIZE`` physical modules.
    """
    for mname, count in counts.items():
        if mname not in library and mname not in library.defects:
            raise ModuleError(
                f"{path}: unknown module {mname!r}; {where} has "
                f"{', '.join(sorted(library.modules[n].label for n in library))}"
            )
        if count:
            library[mname]  # raises for a defective module in use
    if sum(counts.values()) > MAX_SET_SIZE:
        raise ModuleError(
            f"{path}: {sum(counts.values())} physical modules in all; accepted at most "
            f"{MAX_SET_SIZE} (their orderings are counted and enumerated)"
        )
