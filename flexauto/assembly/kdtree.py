"""Exact nearest-neighbour look-up for the IK seed table: pykdtree's KDTree, one thread.

A seed look-up asks for the nearest samples of ONE point. scipy's ``cKDTree.query`` spends
about 11 µs in its Python-level argument handling before it searches (measured on a 2-point
tree), as much as the search of a 16,384-sample table; pykdtree's query costs about 2 µs
around the same exact search (squared Euclidean distances in float64: the same neighbours, in
the same order, as ``cKDTree``; ``tests/test_assembly_ik.py`` checks it on a seed table).

The tree holds the samples sorted by a coarse grid cell of their first three coordinates (the
tcp position: 8 cells a side over the samples' box, ~50 µs for 2,048 samples): the samples of a
leaf tend to lie next to each other in memory. Between two look-ups the IK's steps (and, on a
shared machine, other processes) push the table out of the caches; in the same-run A/B of the
IK benchmark this layout made a solve 1.03-1.12x faster than the samples in their drawn order.
The answers are the same samples (the look-up maps back to the caller's indices).

Leaves hold 32 samples, not pykdtree's 16: with the IK's steps between look-ups (as the
benchmark and synthesis call it) a look-up in the 16,384-sample table of the IMPROV arms took
9.1 / 9.9 us instead of 9.3 / 11.3 us for the nearest sample and 24.6 / 26.9 us instead of
25.9 / 32.3 us for the 16 nearest (median of 15 alternating passes over 200 targets, load
3.8); the same neighbours in the same order (an exact search whatever the leaf size).

pykdtree runs every query in an OpenMP parallel region. For one point that only wakes idle
threads: on a loaded 2-core machine a query took 73 µs with the default team and 3.5 µs with
one thread. Its OpenMP runtime (bundled with the wheel) reads ``OMP_NUM_THREADS`` once, when
it is loaded: the import below sets it to 1 for that moment and restores it, so no other
library's runtime is changed. (Had pykdtree been imported before this module, its runtime
keeps the team it started with: slower, the same answers.)
"""

from __future__ import annotations

import os

import numpy as np
import numpy.typing as npt


def _import_single_threaded() -> type:
    before = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        from pykdtree.kdtree import KDTree
    finally:
        if before is None:
            del os.environ["OMP_NUM_THREADS"]
        else:
            os.environ["OMP_NUM_THREADS"] = before
    return KDTree


_KDTree = _import_single_threaded()
_CELLS = 8  # grid cells a side of the memory layout
_LEAF = 32  # samples per leaf (pykdtree's default is 16)


def _cell_order(points: np.ndarray) -> np.ndarray:
    """Rows of ``points (N, d)`` sorted by their cell of an 8 x 8 x 8 grid over the box of
    the first three coordinates (row-major cells; any order inside a cell).  # (N,)"""
    P = points[:, : min(3, points.shape[1])].T.copy()  # (3, N): contiguous rows, fast reductions
    lo = P.min(axis=1)
    scale = (_CELLS - 1e-3) / np.maximum(P.max(axis=1) - lo, 1e-12)
    cell = ((P - lo[:, None]) * scale[:, None]).astype(np.intp)  # (3, N)
    key = cell[0]
    for row in cell[1:]:
        key = key * _CELLS + row
    return np.argsort(key)


__all__ = ["NearestTree"]


class NearestTree:
    """The samples nearest to one query point, nearest first (exact, Euclidean).

    Args:
        points: The samples.  # (N, d)
    """

    def __init__(self, points: npt.ArrayLike) -> None:
        self.data = np.ascontiguousarray(points, dtype=float)  # (N, d) the caller's order
        self._order = _cell_order(self.data)  # (N,) the tree's row i is the caller's order[i]
        self._tree = _KDTree(np.ascontiguousarray(self.data[self._order]), leafsize=_LEAF)
        self._x = np.empty((1, self.data.shape[1]))  # the query, as pykdtree takes it  # (1, d)
        self.point = self._x[0]  # write the query here, then call one of the look-ups  # (d,)

    def nearest(self) -> int:
        """Index of the sample nearest to :attr:`point`."""
        return int(self._order[self._tree.query(self._x, sqr_dists=True)[1][0]])

    def nearest_k(self, k: int) -> np.ndarray:
        """Indices of the ``k`` samples nearest to :attr:`point`, nearest first.  # (k,)"""
        k = min(k, len(self.data))
        return self._order[self._tree.query(self._x, k=k, sqr_dists=True)[1].reshape(k)]

    def __len__(self) -> int:
        return len(self.data)

    def __repr__(self) -> str:
        return f"NearestTree(samples={len(self.data)}, dims={self.data.shape[1]})"
