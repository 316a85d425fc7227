"""Friction twins: module types the pruned search cannot tell apart.

Two module types are *twins* when their data are equal in everything but their names (and
the names of their bodies, joints) and their joints' friction: the same kind, bodies (mass,
centre of mass, inertia, geoms and their poses, meshes), joints (kind, bodies, poses, limits,
gear, rotor inertia, spring), connectors (body, pose, type, gender, size) and tcp, compared
as exact floats. The IMPROV kit's PB21, PB22 and PB24 are twins (their joints' Coulomb and
viscous friction differ).

Every cut of the search (:mod:`flexauto.synthesis.search`) reads only what twins share: the
connectors and kinds (connector and rules cuts), DOF and lengths (DOF, reach), geometry at
rest (rest collision), joint axes and centres (wrist reach), the tcp group's geoms (tcp
collision). So exchanging the labels of twins maps the tree onto itself, cut for cut: the
subtree below a prefix and the subtree below any prefix that differs from it only in which
twins sit at its twin positions are the same up to that exchange. The walk therefore visits,
of the twins still unused at a node, only the first (in set order), and counts each node it
visits once for every such relabelling of its prefix (:meth:`TwinClasses.weight`); a complete
candidate it streams stands for all its relabellings (:meth:`TwinClasses.relabel`), which are
streamed with it. Only types with a count of 1 in the set are merged (a relabelling is then a
permutation of the class).

The expensive stages up to collision (kinematic + static, collision) read nothing twins do not
share either, once the IK's seed table is drawn from a seed twins share
(:func:`flexauto.synthesis.twin_seed.twin_seed`, re-exported here: the assembly's string with
each module named by its content), so twins' outcomes of those stages are one outcome, with
the twins' body and joint names in the reasons (:meth:`LibraryTwins.rename`);
:mod:`flexauto.synthesis.expensive` shares it between the relabellings the search streams
together.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from itertools import permutations
from math import perm

import numpy as np

from flexauto.geometry import SE3
from flexauto.modules.data import ModuleData
from flexauto.modules.library import ModuleLibrary
from flexauto.synthesis.twin_seed import content_name, twin_seed

__all__ = [
    "LibraryTwins", "TwinClasses", "content_name", "library_twins", "twin_key", "twin_seed",
]  # fmt: skip


def _pose(x: SE3) -> bytes:
    return np.hstack([x.rotation.ravel(), x.translation]).tobytes()


def twin_key(module: ModuleData) -> tuple[object, ...]:
    """Everything of ``module`` but its names and its joints' friction (exact floats)."""
    bodies = {b.name: i for i, b in enumerate(module.bodies)}
    return (
        module.kind,
        tuple((b.inertial.mass, b.inertial.com.tobytes(), b.inertial.inertia.tobytes(),
               tuple((g.kind, g.size, _pose(g.pose), g.collision, g.mesh, g.scale)
                     for g in b.geoms)) for b in module.bodies),
        tuple((j.kind, bodies[j.parent], bodies[j.child], _pose(j.pose_parent),
               _pose(j.pose_child), j.lower, j.upper, j.peak_torque, j.velocity, j.acceleration,
               j.gear_ratio, j.motor_inertia, j.stiffness, j.spring_ref, j.passive)
              for j in module.joints),
        tuple((bodies[c.body], _pose(c.pose), c.type, c.gender, c.size, c.name)
              for c in module.connectors),
        None if module.tcp is None else (bodies[module.tcp[0]], _pose(module.tcp[1])),
    )  # fmt: skip


class TwinClasses:
    """The twin classes of a module set's types (indexed as the search indexes them).

    Args:
        modules: The set's module types.
        counts: How many of each the set holds (only types held once are merged).

    Attributes:
        classes: Each class of two or more twins, type indices in set order.
        of: The class index of each type (-1: not merged).
    """

    def __init__(self, modules: Sequence[ModuleData], counts: Sequence[int]) -> None:
        groups: dict[tuple[object, ...], list[int]] = {}
        for k, (m, c) in enumerate(zip(modules, counts, strict=True)):
            if c == 1:
                groups.setdefault(twin_key(m), []).append(k)
        self.modules = list(modules)
        self.classes = [g for g in groups.values() if len(g) > 1]
        self.of = [-1] * len(modules)
        for i, g in enumerate(self.classes):
            for k in g:
                self.of[k] = i

    def __bool__(self) -> bool:
        return bool(self.classes)

    def skip(self, j: int, remaining: Sequence[int]) -> bool:
        """Whether type ``j`` is left to an earlier twin still unused (``remaining``)."""
        if not self.classes:
            return False
        c = self.of[j]
        if c < 0:
            return False
        for k in self.classes[c]:
            if k == j:
                return False
            if remaining[k]:
                return True
        return False

    def weight(self, seq: Sequence[int]) -> int:
        """How many tree nodes the node ``seq`` stands for: the relabellings of its twins."""
        out = 1
        for i, g in enumerate(self.classes):
            used = sum(1 for k in seq if self.of[k] == i)
            out *= perm(len(g), used)
        return out

    def relabel(self, seq: Sequence[int], prefix: int) -> Iterator[tuple[int, ...]]:
        """``seq`` under every relabelling of the twins in its first ``prefix`` positions
        (``seq`` itself first): the twins there are the first of their class, in order (as
        the walk places them); each relabelling maps them to any others and the class's
        unused twins, in order, to the rest, in order."""
        per_class: list[list[dict[int, int]]] = []
        for i, g in enumerate(self.classes):
            used = [k for k in seq[:prefix] if self.of[k] == i]
            maps = []
            for image in permutations(g, len(used)):
                rest = [k for k in g if k not in image]
                maps.append(dict(zip(used + g[len(used) :], list(image) + rest, strict=True)))
            per_class.append(maps)
        yield from _apply(tuple(seq), per_class, {})

    def rename(self, reason: str, seq: Sequence[int], other: Sequence[int]) -> str:
        """``reason``, given for ``seq``, as it reads for its relabelling ``other``: the
        bodies, joints and modules at the positions where they differ, as the assembled model
        names them (``m<position>_<name>``), renamed to the twin's."""
        for p, (a, b) in enumerate(zip(seq, other, strict=True)):
            if a == b:
                continue
            ma, mb = self.modules[a], self.modules[b]
            pairs = [(x.name, y.name) for x, y in zip(ma.bodies, mb.bodies, strict=True)]
            pairs += [(x.name, y.name) for x, y in zip(ma.joints, mb.joints, strict=True)]
            pairs += [(ma.name, mb.name)]
            table = {f"m{p}_{x}": f"m{p}_{y}" for x, y in pairs}
            keys = "|".join(re.escape(k) for k in sorted(table, key=len, reverse=True))
            reason = re.sub(f"(?<![A-Za-z0-9_])(?:{keys})(?![A-Za-z0-9])", _lookup(table), reason)
        return reason

    def __repr__(self) -> str:
        return f"TwinClasses({self.classes})"


def _lookup(table: dict[str, str]) -> Callable[[re.Match[str]], str]:
    return lambda m: table[m.group(0)]


def _apply(
    seq: tuple[int, ...], per_class: list[list[dict[int, int]]], sigma: dict[int, int]
) -> Iterator[tuple[int, ...]]:
    if not per_class:
        yield tuple(sigma.get(k, k) for k in seq)
        return
    for m in per_class[0]:
        yield from _apply(seq, per_class[1:], {**sigma, **m})


class LibraryTwins:
    """The twin classes of a whole module library (every module counted once).

    Args:
        library: The library (its order decides each class's first module).

    Attributes:
        first: For each module that has twins, the name of the first of its class (which
            modules have twins).
    """

    def __init__(self, library: ModuleLibrary) -> None:
        self.names = list(library.modules)
        self.index = {n: k for k, n in enumerate(self.names)}
        self.classes = TwinClasses([library.modules[n] for n in self.names], [1] * len(self.names))
        self.first = {
            self.names[k]: self.names[g[0]] for g in self.classes.classes for k in g
        }  # fmt: skip

    def sequence(self, names: Sequence[str]) -> str:
        """The assembly string of the first relabelling of ``names``: each class's twins
        named, in the order they appear, by the class's modules in library order (the last
        of them repeated when the assembly holds more). Assemblies that differ only in which
        twins they hold share it; one whose twins come in library order keeps its own."""
        classes, members = self.classes, self.classes.classes
        used = [0] * len(members)
        out = []
        for n in names:
            c = classes.of[self.index[n]] if n in self.first else -1
            if c < 0:
                out.append(n)
                continue
            out.append(self.names[members[c][min(used[c], len(members[c]) - 1)]])
            used[c] += 1
        return ",".join(out)

    def rename(self, reason: str, names: Sequence[str], other: Sequence[str]) -> str:
        """``reason``, given for the assembly ``names``, as it reads for ``other`` (the same
        assembly with twins exchanged)."""
        idx = self.index
        return self.classes.rename(reason, [idx[n] for n in names], [idx[n] for n in other])

    def __repr__(self) -> str:
        return f"LibraryTwins({[[self.names[k] for k in g] for g in self.classes.classes]})"


_LIBRARIES: dict[int, tuple[ModuleLibrary, LibraryTwins]] = {}


def library_twins(library: ModuleLibrary) -> LibraryTwins:
    """The library's twins, computed once per library object."""
    held = _LIBRARIES.get(id(library))
    if held is None or held[0] is not library:
        held = (library, LibraryTwins(library))
        _LIBRARIES[id(library)] = held
        while len(_LIBRARIES) > 8:  # the oldest go (a process rarely holds more)
            del _LIBRARIES[next(iter(_LIBRARIES))]
    return held[1]
