"""Point-cloud operations shared by the boundary samplers (pure numpy, O(n) by a cell hash).

:func:`pairs_within` finds close pairs, :func:`close_pairs` orders them, :func:`thin_mask`
thins a cloud greedily, :func:`voxel_first` keeps one point per voxel and
:func:`group_offsets` numbers the items of consecutive groups (the index arithmetic of
every vectorized "repeat per item" loop here and in :mod:`turbsph.solver.mesh`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["group_offsets", "pairs_within", "close_pairs", "thin_mask", "voxel_first"]

#: the 27 cell offsets of a cell's neighbourhood (read-only)
NEIGHBOUR_CELLS = np.array(
    [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)],
    dtype=np.int64,
)
NEIGHBOUR_CELLS.setflags(write=False)


def group_offsets(counts: np.ndarray) -> np.ndarray:
    """``0 .. counts[g] - 1`` for every group ``g`` in turn: each item's index within its group."""
    return np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)


def pairs_within(
    a: np.ndarray, b: np.ndarray, radius: float, chunk: int = 200_000
) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs ``(i, j)`` with ``|a[i] - b[j]| < radius``, each once (int64 arrays).

    ``radius`` is also the hash cell size; ``chunk`` query points of ``a`` are processed at once.
    """
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if len(a) == 0 or len(b) == 0:
        return empty
    origin = np.minimum(a.min(axis=0), b.min(axis=0))
    ca = np.floor((a - origin) / radius).astype(np.int64) + 1
    cb = np.floor((b - origin) / radius).astype(np.int64) + 1
    dims = np.maximum(ca.max(axis=0), cb.max(axis=0)) + 2
    exact = float(dims[0]) * float(dims[1]) * float(dims[2]) < 2.0**62

    def key(c: np.ndarray) -> np.ndarray:
        if exact:
            return (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
        # hashed keys may collide: collisions only add candidates that the
        # distance test rejects, or duplicate pairs removed below
        with np.errstate(over="ignore"):
            return (c[:, 0] * 73856093) ^ (c[:, 1] * 19349663) ^ (c[:, 2] * 83492791)

    kb = key(cb)
    order = np.argsort(kb, kind="stable")
    kb_sorted = kb[order]
    r2 = radius * radius
    out_a: list[np.ndarray] = []
    out_b: list[np.ndarray] = []
    for s in range(0, len(a), chunk):
        ca_c = ca[s : s + chunk]
        a_c = a[s : s + chunk]
        idx_c = np.arange(s, s + len(ca_c), dtype=np.int64)
        for off in NEIGHBOUR_CELLS:
            ka = key(ca_c + off)
            start = np.searchsorted(kb_sorted, ka, side="left")
            end = np.searchsorted(kb_sorted, ka, side="right")
            cnt = end - start
            if int(cnt.sum()) == 0:
                continue
            rep = np.repeat(np.arange(len(ka)), cnt)
            jb = order[group_offsets(cnt) + start[rep]]
            d = a_c[rep] - b[jb]
            m = np.einsum("ij,ij->i", d, d) < r2
            out_a.append(idx_c[rep[m]])
            out_b.append(jb[m])
    if not out_a:
        return empty
    ia = np.concatenate(out_a)
    ib = np.concatenate(out_b)
    if not exact and len(ia):
        pairs = np.unique(np.stack([ia, ib], axis=1), axis=0)
        ia, ib = pairs[:, 0], pairs[:, 1]
    return ia, ib


def close_pairs(
    points: np.ndarray, radius: float, rank: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs ``(i, j)`` of ``points`` closer than ``radius``, each once, ``i`` first in ``rank`` (default: input order)."""
    i, j = pairs_within(points, points, radius)
    sel = i < j if rank is None else rank[i] < rank[j]
    return i[sel], j[sel]


def thin_mask(points: np.ndarray, radius: float, rank: np.ndarray | None = None) -> np.ndarray:
    """Greedy thinning: keep-mask such that no two kept points are closer than ``radius``.

    Equivalent to visiting points in increasing ``rank`` (default: input order) and keeping a
    point when no already kept point lies within ``radius`` (lexicographically first maximal
    independent set), computed with vectorized rounds.
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=bool)
    i, j = close_pairs(points, radius, rank)  # i has priority over j
    status = np.zeros(n, dtype=np.int8)  # 0 undecided, 1 kept, 2 dropped
    while True:
        und = status == 0
        if not und.any():
            break
        hit = np.zeros(n, dtype=bool)
        hit[j[status[i] == 1]] = True
        hit[i[status[j] == 1]] = True
        status[und & hit] = 2
        und = status == 0
        blocked = np.zeros(n, dtype=bool)
        blocked[j[und[i] & und[j]]] = True
        status[und & ~blocked] = 1
        live = (status[i] == 0) | (status[j] == 0)
        i, j = i[live], j[live]
    return status == 1


def voxel_first(points: np.ndarray, cell: float) -> np.ndarray:
    """Keep-mask selecting the first point of every occupied voxel of size ``cell``."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    c = np.floor((points - points.min(axis=0)) / cell).astype(np.int64)
    _, first = np.unique(c, axis=0, return_index=True)
    keep = np.zeros(len(points), dtype=bool)
    keep[first] = True
    return keep
