"""An assembly: an ordered sequence of modules (the paper's ``ModRob``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from flexauto.errors import AssemblyError
from flexauto.geometry import SE3, rot_x
from flexauto.modules.data import Body, Joint, ModuleData, size_text
from flexauto.modules.library import ModuleLibrary

__all__ = ["Assembly", "JointInfo", "mating", "module_length", "module_tree"]

_FLIP = SE3.from_rotation(rot_x(np.pi))


def mating(module: ModuleData) -> SE3:
    """Pose of ``module``'s root body in the frame of the connector it is attached to.

    Connectors mate when their frames coincide up to a rotation of pi about x; a module
    without a proximal connector (a base) is placed by its ``base`` connector in the same
    way, or by its root body frame when it has none.
    """
    conn = module.connector("proximal") or module.connector("base")
    if conn is None:
        return SE3.identity()
    return _FLIP @ conn.pose.inverse()


def module_tree(module: ModuleData) -> list[tuple[Body, Joint | None]]:
    """Bodies in depth-first order from the root, each with the joint that moves it.

    The MJCF assembler and the pinocchio builder both walk this order, so their joints
    come out in the same order.
    """
    by_parent: dict[str, list[Joint]] = {}
    for joint in module.joints:
        by_parent.setdefault(joint.parent, []).append(joint)
    out: list[tuple[Body, Joint | None]] = []

    def visit(body: Body, joint: Joint | None) -> None:
        out.append((body, joint))
        for child in by_parent.get(body.name, []):
            visit(module.body(child.child), child)

    visit(module.root, None)
    return out


@dataclass(frozen=True)
class JointInfo:
    """One joint of an assembly, as it appears in every model built from it.

    Attributes:
        name: Unique joint name in the assembled models (``m<index>_<joint>``).
        module_index: Position of its module in the sequence.
        joint: The module's joint data.
        on_tcp_chain: Whether it moves the tcp (tool fingers do not).
    """

    name: str
    module_index: int
    joint: Joint
    on_tcp_chain: bool

    def __repr__(self) -> str:
        return f"JointInfo({self.name!r}, {self.joint.kind}, tcp_chain={self.on_tcp_chain})"


def _prefix(index: int) -> str:
    return f"m{index}_"


@dataclass(frozen=True, eq=False)
class Assembly:
    """An ordered sequence of modules, base first and end-effector last.

    Build one with :meth:`from_string`, e.g.
    ``Assembly.from_string("base,pb145,link350,pb145,link350,pb115,pen")``.
    """

    modules: tuple[ModuleData, ...]

    def __post_init__(self) -> None:
        mods = self.modules
        if len(mods) < 2:
            raise AssemblyError(f"assembly {self.sequence!r} needs at least a base and a tool")
        for i, (a, b) in enumerate(pairwise(mods)):
            out, into = a.connector("distal"), b.connector("proximal")
            if out is None:
                raise AssemblyError(
                    f"assembly {self.sequence!r}: module {i} '{a.label}' has no distal "
                    "connector, so nothing can follow it"
                )
            if into is None:
                raise AssemblyError(
                    f"assembly {self.sequence!r}: module {i + 1} '{b.label}' has no proximal "
                    "connector, so it can only come first"
                )
            if not out.mates_with(into):
                raise AssemblyError(
                    f"assembly {self.sequence!r}: connector of module {i} '{a.label}' "
                    f"({out.type}/{out.gender}/{size_text(out.size)}) does not mate with module "
                    f"{i + 1} '{b.label}' ({into.type}/{into.gender}/{size_text(into.size)})"
                )
        if mods[-1].tcp is None:
            raise AssemblyError(
                f"assembly {self.sequence!r}: the last module '{mods[-1].label}' has no tcp; "
                "end with an end-effector"
            )

    @classmethod
    def from_names(cls, names: Sequence[str], library: ModuleLibrary | None = None) -> Assembly:
        """From module names (a name may also be a timor module's header name)."""
        library = library or ModuleLibrary.from_folder()
        return cls(tuple(library[n] for n in names))

    @classmethod
    def from_string(cls, text: str, library: ModuleLibrary | None = None) -> Assembly:
        """From ``"base,pb145,link350,pb145,link350,pb115,pen"``.

        Raises:
            AssemblyError: Empty entries, or modules that cannot follow each other.
            ModuleError: A name is unknown to ``library`` or its data is defective.
        """
        names = [n.strip() for n in text.split(",")]
        if not text.strip() or any(not n for n in names):
            raise AssemblyError(
                f"assembly string {text!r} has an empty entry; write module names separated "
                "by commas, e.g. 'base,pb145,link350,pb115,pen'"
            )
        return cls.from_names(names, library)

    @property
    def names(self) -> tuple[str, ...]:
        """Module names in order."""
        return tuple(m.name for m in self.modules)

    @property
    def sequence(self) -> str:
        """The assembly string."""
        return ",".join(self.names)

    @property
    def joints(self) -> tuple[JointInfo, ...]:
        """Every joint, in model order (depth first, module by module)."""
        out = []
        last = len(self.modules) - 1
        for k, module in enumerate(self.modules):
            chain = _tcp_chain(module) if k == last else None
            for _, joint in module_tree(module):
                if joint is not None:
                    on_chain = chain is None or joint.child in chain
                    out.append(JointInfo(_prefix(k) + joint.name, k, joint, on_chain))
        return tuple(out)

    @property
    def dof(self) -> int:
        """Actuated joints of the arm (tool joints, e.g. gripper fingers, excluded)."""
        return sum(
            1
            for info in self.joints
            if not info.joint.passive and self.modules[info.module_index].kind != "eef"
        )

    @property
    def mass(self) -> float:
        """Total mass of all modules [kg]."""
        return float(sum(m.mass for m in self.modules))

    @property
    def reach(self) -> float:
        """Upper bound of the distance from the base origin to the tcp [m].

        Per module, the lengths along proximal connector -> each joint origin on the way to
        the distal connector (or tcp) -> that connector, plus the travel of prismatic
        joints; the triangle inequality makes the sum a bound for every configuration.
        """
        total = 0.0
        for k, module in enumerate(self.modules):
            total += module_length(module, first=k == 0)
        return total

    def prefix(self, index: int) -> str:
        """Name prefix of module ``index`` in the assembled models."""
        return _prefix(index)

    def __repr__(self) -> str:
        return f"Assembly({self.sequence!r}, dof={self.dof}, mass={self.mass:.3f} kg)"


def _tcp_chain(module: ModuleData) -> set[str]:
    """Names of the bodies from the root to the tcp body."""
    assert module.tcp is not None
    parent = {j.child: j.parent for j in module.joints}
    body, chain = module.tcp[0], set()
    while True:
        chain.add(body)
        if body not in parent:
            return chain
        body = parent[body]


def module_length(module: ModuleData, first: bool) -> float:
    """Upper bound of the distance the module spans, entry to exit, at any configuration [m].

    Entry: the proximal connector (the base frame origin for the ``first`` module); exit: the
    distal connector or the tcp. Summed over modules this is :attr:`Assembly.reach`.
    """
    exit_conn = module.connector("distal")
    exit_point = (exit_conn.body, exit_conn.pose) if exit_conn is not None else module.tcp
    assert exit_point is not None
    frame_of: dict[str, SE3] = {module.root.name: SE3.identity()}  # body frames at q = 0
    for body, joint in module_tree(module):
        if joint is not None:
            frame_of[body.name] = frame_of[joint.parent] @ joint.pose_parent @ joint.pose_child
    parent_joint = {j.child: j for j in module.joints}
    chain: list[Joint] = []  # joints from the exit body back to the root
    name = exit_point[0]
    while name in parent_joint:
        chain.append(parent_joint[name])
        name = parent_joint[name].parent
    entry = module.connector("proximal") or module.connector("base")
    points = [entry.pose.translation if entry is not None and not first else np.zeros(3)]
    points += [(frame_of[j.parent] @ j.pose_parent).translation for j in reversed(chain)]
    points.append((frame_of[exit_point[0]] @ exit_point[1]).translation)
    travel = sum(max(abs(j.lower), abs(j.upper)) for j in chain if j.kind == "prismatic")
    return float(sum(np.linalg.norm(b - a) for a, b in pairwise(points))) + travel
