"""Pruned tree search: assemblies grown module by module from the base, branches cut early.

The rules stage lists every assembly the set's rules and connectors allow; on a real kit that
is far too many (IMPROV: 1.5e8). This search walks the same tree depth first over module
*types* (identical modules are interchangeable, as in :mod:`flexauto.assembly.enumerate`) and
cuts a branch as soon as no completion of it can pass a stage:

* ``connector``: the next module's proximal connector does not mate with the distal one
  (type, gender, size from the module data);
* ``rules``: the set's kind rules (first, after_base, no_adjacent, last / before_eef);
* ``dof``: the prefix's DOF plus the DOF of every remaining module is below the task's need;
* ``reach``: the prefix's reach bound plus the longest completion the remaining modules allow
  (all remaining non-tool modules plus the longest remaining tool) is shorter than the
  distance from the base to the farthest sampled pose;
* ``rest collision`` (``rest=True``): the newest module of the prefix collides at rest;
* ``wrist reach`` (``wrist=True``, complete candidates): the chain of joint centres cannot
  put the wrist where some waypoint needs it;
* ``tcp collision`` (``tcp=True``, complete candidates): what the tcp carries (everything
  after the last arm joint) collides at some waypoint at every pose the IK may return.

Every bound is an upper bound of what any completion achieves, so a cut never loses an
assembly the flat stages would pass (the tests compare with brute force). A static-torque
lower bound is not used: without the joint configuration the gravity and task torques of a
joint can be zero (the arm can hold its load over the joint axis), so the only sound bound
is 0. Complete candidates that pass are streamed; memory stays proportional to the depth.

How cut subtrees are counted and charged to the funnel's stages (and when
:meth:`PrunedSearch.count_complete` walks the tree instead):
:mod:`flexauto.synthesis.search_stats`.

Why the three further cuts never lose an assembly the expensive stages would pass
-------------------------------------------------------------------------------
**Rest collision.** The collision stage accepts a candidate only if the start-up move from
rest (every arm joint 0, the tool unloaded) to the path's first configuration is routed
free; every route it tries starts by checking the rest configuration itself
(:func:`flexauto.control.startup.first_collision`). So a candidate whose rest configuration
the rules reject is eliminated there (or earlier). At rest each module's pose depends only
on the modules before it. Appending modules changes none of those poses, no rigid group of an
earlier body (groups are delimited by joints before them), and removes no checked pair (the
assembler excludes only pairs within a module and between neighbours): a collision of a prefix
at rest is a collision of every completion. :class:`~flexauto.synthesis.rest.RestScene` reports
a collision only for a pair the assembled model checks, measured by MuJoCo's narrow phase on
the same geoms, deeper than the rules' tolerance plus a margin (details there). The tests
compare it with every candidate's own model.

**Wrist reach.** Take the arm's revolute joints in chain order and on each axis the points
nearest the neighbouring axes (:mod:`flexauto.synthesis.centre_chain`): ``P_0 ... P_m``. A point on
the axis of joint ``i`` is fixed in both bodies that joint connects (a rotation keeps its
axis). Consecutive points therefore sit in one rigid body (the child of one joint, which is
the parent of the next, or both on one axis), so ``d_i = |P_i - P_{i-1}|`` is the same in
every configuration. ``P_0`` lies in the world's rigid group (no joint before the first),
``P_m`` in the tcp's (no arm joint after the last; the tool's held joints move it by at most
their half travel about the mid value used, ``slack``). For a waypoint ``T`` the kinematic
stage accepts a tcp pose within ``POSITION_TOL`` and ``ROTATION_TOL`` of it (with a free tool
axis, any turn about the tool axis), so the wrist ``P_m = T' w`` lies within
``e = POSITION_TOL + (|w| + slack) ROTATION_TOL + slack`` of the ideal point ``T w`` (chord
at most arc), or of the circle the free turn sweeps. The triangle inequality on the polygon
``P_0 ... P_m`` gives ``|P_m - P_0| <= sum d`` and, for the longest segment ``d_j``,
``d_j <= |P_m - P_0| + (sum d - d_j)``: if at some waypoint every possible wrist distance from
``P_0`` lies outside ``[max(0, 2 max d - sum d), sum d]``, no configuration reaches that
waypoint (joint limits only shrink the reachable set).

The elbow: at a joint module of two axes meeting at its centre ``c`` between two others, the
segment in (to the previous centre) is fixed in its input body at ``alpha`` from the first
axis, the segment out fixed in its output body at ``gamma`` from the second. Turning about the
first axis puts the segment in at some ``psi`` in ``[|alpha - beta|, min(alpha + beta, 2 pi -
alpha - beta)]`` from the second axis; turning about the second puts the segment out anywhere
on its cone about it, at ``|psi - gamma|`` to ``min(psi + gamma, 2 pi - psi - gamma)`` from
the segment in. So the distance between the previous and the next centre lies in
``[sqrt(a^2 + b^2 - 2 a b cos lo), sqrt(a^2 + b^2 - 2 a b cos hi)]``, and the polygon test
holds with that pair as one segment of a range of lengths (``l_i <= s_i <= h_i``: the span is
at most ``sum h`` and at least ``max_i(l_i - sum_(j != i) h_j)``, triangle inequality again).
With straight links on both sides of a PowerBall the angle is exactly 90 degrees.

The cone: when the last joint module has two axes meeting at its centre ``c`` (a PowerBall),
the previous point ``P`` is fixed in its input body, at the fixed angle ``alpha`` from the first
axis ``a1``. Turning about ``a1`` (through ``c``) keeps that angle; the second axis ``a2`` is
fixed in the body between the two joints at the angle ``beta`` from ``a1``, so the angle of
``P - c`` with ``a2`` lies in ``[|alpha - beta|, min(alpha + beta, 2 pi - alpha - beta)]``
(spherical triangle inequality), and turning about ``a2`` keeps that. ``a2`` is fixed in the
tcp frame: at a waypoint it is ``R a2`` within ``ROTATION_TOL`` (with a free tool axis: on the
cone about the tool axis, widened by its angle to it). So ``P`` lies on a known zone of the
sphere of radius ``d`` about the wrist, and must be at a distance from ``P_0`` the rest of the
polygon spans; the zone's distance range from ``P_0`` is exact
(:func:`flexauto.synthesis.wrist._zone_distances`), widened by ``e``. Modules with a prismatic
arm joint or a held revolute joint on the chain claim no invariant: no cut.

**Tcp collision.** Let ``J`` be the last module with arm joints and ``F`` the first. A body of
the tool whose path from the tool's root holds only the tool's held joints on the way to the
tcp, every body of the links after ``J``, and the bodies of ``J`` after all of its joints on
the chain to its exit (the *tcp group*) have one fixed pose ``X_b`` in the tcp frame: no arm
joint lies between them and the tcp, and the held tool joints sit at the value the kinematic
stage holds them at (the spring slide compressed by the task's press force, ``CandidateArm``),
which the collision stage's path keeps. The bodies of ``J`` that carry its last joint turn
against the tcp only about that joint's axis, which is fixed in the tcp frame: a ball centred
on the axis that lies inside one of their geoms lies inside it at every turn (a sphere of
radius ``r`` whose centre is ``e`` from the axis holds the ball of radius ``r - e`` about the
centre's foot on the axis), so that *core ball* belongs to the tcp group too, and a collision
of the ball is one of the geom (penetration depth only grows with the shape). Likewise the base
side (the modules before ``F`` and ``F``'s bodies before its first joint: the *world group*)
has one pose in the world. The kinematic stage returns, for waypoint ``T = (p, R)``, a
configuration whose tcp is ``T' = (p', R')`` with ``|p' - p| <= POSITION_TOL`` and the rotation
``R' R^T`` (with a free tool axis: the one taking the tool axis ``R z`` to ``R' z``, the rest a
turn ``theta`` about the tool axis, ``R' = C R R_z(theta)``) of angle at most ``ROTATION_TOL``;
the collision stage checks that configuration (the dense path holds every waypoint's
configuration). A point ``x`` of the tcp group (in the tcp frame) is then at
``p' + C R R_z(theta) x``, at most
``POSITION_TOL + |x| ROTATION_TOL + rho(x) |theta - theta_k|`` from where it is at
``T R_z(theta_k)`` (``rho``: its distance from the tool axis; chord at most arc). Penetration
depth of convex shapes changes by at most the largest displacement of a point (push the moved
shape on along the normal of the plane that separates the translated original). So if a pair of
a tcp group geom and a scene collision geom (or a world group geom of a module neither the same
nor a neighbour: the assembler's exclusions; never one rigid group or a parent's, joints lie
between) measures, at ``T R_z(theta_k)``, deeper than its limit under the rules
(``TOUCH_TOLERANCE``; for the tip against the scene the slide's remaining travel ``q - lower``)
plus ``POSITION_TOL + r ROTATION_TOL + TCP_MARGIN`` (``r``: the geom's bounding sphere's
farthest point from the tcp), it is a collision at every turn within ``s / rho`` of ``theta_k``
(``s`` what is left over). Intervals that cover the whole circle (without a free axis: the one
pose) make the waypoint a collision for every configuration the kinematic stage can return, so
the candidate fails the collision stage there or fails the kinematic stage
(:mod:`flexauto.synthesis.tcp_group`). The verdict depends on the world group's modules, the
modules from ``J`` on and whether ``J`` and ``F`` are neighbours, which is what it is memoised
on. Which pairs are measured is decided by upper bounds of the depth (bounding spheres and
boxes): an error there could only lose cuts. The tests check every candidate it charges through
the stages, and the contacts it predicts on random configurations of cut assemblies in their
own MuJoCo models.

**Twins** (:mod:`flexauto.synthesis.twins`). Module types whose data differ only in names and
joint friction read the same in every cut above, so relabelling them maps the tree onto itself
cut for cut. Of the twins still unused at a node the walk visits only the first; every count
at a visited node (explored, cuts, the candidates a cut charges, the complete candidates
streamed) is taken once for each relabelling of the node's twins, and a streamed candidate's
relabellings are streamed with it, its eliminations named for each (their reasons with the
twins' body names). Streamed set, counts and names equal those of the walk over every
relabelling (tested); only the order differs: relabellings come together.

**What no further cut of this kind can do** (``benchmarks/bench_synthesis_db.py --oracle``).
Each cut above shows that at some waypoint no configuration reaches the pose free of
collision within the limits; so does any cut judged pose by pose (a static-torque lower
bound, an orientation-rank argument, a collision that holds for every joint value). On the
IMPROV door, 185 of the 232 survivors of 2,000 uniform samples have such a configuration at
every one of the 108 waypoints (multi-start IK found one), so no such cut removes them: the
ratio to the rules alone cannot pass about 10.8x that way (today 8.6x). They fail later
because no branch of the kinematic stage's starts is both continuous and free (the branch
followed loses the path, or every complete one collides between or at its waypoints).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from flexauto.geometry import SE3
from flexauto.modules.sets import ModuleSet
from flexauto.synthesis.rest import RestScene
from flexauto.synthesis.search_stats import CUT_REASONS, SEARCH_STAGES, ChargedTree, SearchStats
from flexauto.synthesis.task import SynthesisTask
from flexauto.synthesis.tcp_group import TcpGroup
from flexauto.synthesis.wrist import WristReach

__all__ = ["CUT_REASONS", "SEARCH_STAGES", "PrunedSearch", "SearchStats"]


class PrunedSearch(ChargedTree):
    """The pruned tree of one module set for one task.

    The tables, the rule counts and the DOF / reach bounds are
    :class:`~flexauto.synthesis.search_tree.SearchTree`'s; this adds the cuts and the walk.

    Args:
        module_set: Modules, counts and rules.
        task: The task (required DOF, sampled poses, base pose); None: no bounds, only the
            rules and connectors (the rules stage alone).
        rest: Cut prefixes that collide at rest (``rest collision``; needs ``task``).
        wrist: Drop complete candidates the chain of joint centres cannot fit to the task
            (``wrist reach``; needs ``task``).
        tcp: Drop complete candidates whose tcp group collides at some waypoint at every
            pose the kinematic stage accepts (``tcp collision``; needs ``task``).
    """

    def __init__(
        self,
        module_set: ModuleSet,
        task: SynthesisTask | None,
        rest: bool = False,
        wrist: bool = False,
        tcp: bool = False,
    ) -> None:
        super().__init__(module_set, task)
        mods = self.modules
        self.rest = RestScene(mods, self.counts, task) if task is not None and rest else None
        self.wrist = WristReach(mods, task) if task is not None and wrist else None
        self.tcp = TcpGroup(mods, self.counts, task) if task is not None and tcp else None

    def count_complete(self) -> int:
        """Complete candidates :meth:`stream` yields, counted without listing them.

        With the DOF and reach bounds alone a memoised recursion counts them
        (:meth:`~flexauto.synthesis.search_tree.SearchTree._count_bounded`). With the
        ``rest collision``, ``wrist reach`` or ``tcp collision`` cut, which depend on the order
        of the modules, it walks the tree (not while a :meth:`stream` of this search is
        running).
        """
        if self.rest is not None or self.wrist is not None or self.tcp is not None:
            saved, limit = self.stats, self.name_limit
            self.stats, self.name_limit = SearchStats(total=saved.total), 0
            try:
                return sum(1 for _ in self.stream())
            finally:
                self.stats, self.name_limit = saved, limit
        return self._count_bounded()

    # -- the walk ----------------------------------------------------------------------------

    def stream(
        self, on_eliminated: Callable[[str, str, str], None] | None = None
    ) -> Iterator[tuple[str, ...]]:
        """Complete candidates that pass every bound, depth first, types in set-file order.

        Args:
            on_eliminated: Called with (assembly, stage, reason) for each complete candidate
                a bound eliminates: always for a complete node, for the candidates of a cut
                subtree while :attr:`name_limit` allows (else they are only counted).
        """
        st = self.stats
        remaining = list(self.counts)
        for s, ok in enumerate(self.first):
            if self.twins.skip(s, remaining):
                continue
            if not ok:
                st.cuts["rules"] += self._weight([s])
                continue
            remaining[s] -= 1
            yield from self._walk(
                [s], remaining, self.dof[s], self.length_first[s], self.base_pose, 0,
                on_eliminated,
            )  # fmt: skip
            remaining[s] += 1

    def _walk(
        self,
        seq: list[int],
        remaining: list[int],
        dof: int,
        reach: float,
        entry: SE3,
        joints: int,
        on_eliminated: Callable[[str, str, str], None] | None,
    ) -> Iterator[tuple[str, ...]]:
        """The node ``seq`` and below; ``entry`` and ``joints``: the frame the newest module
        is mounted on at rest (world) and the joints on the chain before it."""
        prev = seq[-1]
        copy = self.counts[prev] - remaining[prev] - 1
        if self.rest is not None:
            self.rest.place(prev, copy, len(seq) - 1, entry, joints)
        try:
            yield from self._node(seq, remaining, dof, reach, entry, joints, copy, on_eliminated)
        finally:
            if self.rest is not None:
                self.rest.park(prev, copy)

    def _node_cut(
        self, seq: list[int], rem: tuple[int, ...], dof: int, reach: float, copy: int
    ) -> tuple[str, str]:
        """The cut of the node's whole subtree (itself included) and why, or ("", "")."""
        prev = seq[-1]
        if self.extendable[prev]:
            cut = self._bound(dof, reach, rem)
            if cut:
                return cut, self._why(cut, dof, reach, rem)
        if self.rest is not None:
            why = self.rest.collision(prev, copy)
            if why:
                return "rest collision", why
        return "", ""

    def _leaf_cut(self, seq: list[int], dof: int, reach: float) -> tuple[str, str]:
        """The stage that eliminates the complete node itself and why, or ("", "")."""
        cut = self._bound(dof, reach, self._none)
        if cut:
            return cut, self._why(cut, dof, reach, self._none)
        if self.wrist is not None:
            why = self.wrist.reason(seq)
            if why:
                return "wrist reach", why
        if self.tcp is not None:
            why = self.tcp.reason(seq)
            if why:
                return "tcp collision", why
        return "", ""

    def _node(
        self,
        seq: list[int],
        remaining: list[int],
        dof: int,
        reach: float,
        entry: SE3,
        joints: int,
        copy: int,
        on_eliminated: Callable[[str, str, str], None] | None,
    ) -> Iterator[tuple[str, ...]]:
        st = self.stats
        st.explored += self._weight(seq)
        st.visited += 1
        prev, depth = seq[-1], len(seq)
        rem = tuple(remaining)
        ext = self.extendable[prev]
        if depth > 1:
            here = self._is_complete(seq[-2], prev)
            cut, why = self._node_cut(seq, rem, dof, reach, copy)
            if not cut and here:
                cut, why = self._leaf_cut(seq, dof, reach)  # the node itself
                if cut and ext:  # only the node goes; its extensions may still pass
                    self._drop(cut, seq, why, 1, on_eliminated)
                    cut = ""
                elif not cut:
                    for other in self._relabel(seq, depth):  # the node and its twins
                        st.complete += 1
                        yield tuple(self.names[k] for k in other)
            if cut:
                self._cut(cut, why, seq, remaining, dof, here, on_eliminated)
                return
        if not ext:
            return
        if self.rest is not None:
            info = self.rest.info[prev]
            entry, joints = entry @ info.through, joints + info.joints
        for j, left in enumerate(remaining):
            if not left or self.twins.skip(j, remaining):  # a twin's branch is walked once
                continue
            if not self.mates[prev][j]:
                st.cuts["connector"] += self._weight([*seq, j])
                continue
            if not (self.kinds_ok[prev][j] and (depth != 1 or self.after_base[j])):
                st.cuts["rules"] += self._weight([*seq, j])
                continue
            remaining[j] -= 1
            seq.append(j)
            yield from self._walk(
                seq, remaining, dof + self.dof[j], reach + self.length[j], entry, joints,
                on_eliminated,
            )  # fmt: skip
            seq.pop()
            remaining[j] += 1
