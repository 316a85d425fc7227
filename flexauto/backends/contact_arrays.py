"""MuJoCo's contacts, read without building views per call.

Each read of a ``data.contact`` field builds a new view (about 0.5-1 us each in mujoco
4.0.1; iterating ``data.contact`` objects costs far more). MuJoCo keeps the contacts at the
start of the data's arena (``d->contact = d->arena``, for the data's lifetime), so two
strided views over the whole arena, made once per scratch ``MjData`` and checked against
``data.contact`` then, serve every later call: the first ``ncon`` rows are the contacts of
the last ``mj_collision``. Where the check fails (another layout), the fields are read each
call instead.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["ContactViews", "arena_views", "contact_arrays"]

# per scratch MjData, by id: the data itself (kept alive beside its views), then the views
ContactViews = dict[int, tuple[mujoco.MjData, np.ndarray | None, np.ndarray | None]]


def contact_arrays(views: ContactViews, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Each contact's distance [m] and geom pair in ``data`` (``ncon >= 1``; read the first
    ``ncon`` rows), through ``data``'s views in ``views`` (made there on first use).
    # (>= ncon,), (>= ncon, 2)"""
    entry = views.get(id(data))
    if entry is None or entry[0] is not data:
        entry = (data, *arena_views(data))
        if len(views) >= 8:  # scratch datas of one model: a handful; never grow
            views.clear()
        views[id(data)] = entry
    if entry[1] is None or entry[2] is None:
        contact = data.contact
        return contact.dist, contact.geom
    return entry[1], entry[2]


def arena_views(data: mujoco.MjData) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Views of every contact's ``dist`` and ``geom`` that fit in ``data``'s arena, or
    ``(None, None)`` where they do not match ``data.contact`` (needs ``ncon >= 1``).
    # (rows,), (rows, 2)"""
    contact = data.contact
    dist, geom = contact.dist, contact.geom  # (ncon,), (ncon, 2): strided over mjContact
    stride = dist.strides[0]
    if stride <= 0 or geom.strides[0] != stride:
        return None, None
    rows = int(data.narena) // stride
    strided = np.lib.stride_tricks.as_strided
    all_dist = strided(dist, shape=(rows,), strides=(stride,), writeable=False)
    all_geom = strided(geom, shape=(rows, 2), strides=geom.strides, writeable=False)
    n = data.ncon
    if not (np.array_equal(all_dist[:n], dist) and np.array_equal(all_geom[:n], geom)):
        return None, None
    return all_dist, all_geom
