"""A uniform cell grid over a box, with points sorted by cell, walked row by row inside a sphere.

Why not ``wp.HashGrid``: its query visits every cell of the box [q - r, q + r] (27 cells of side r
for the neighbour lists at r = H, 125 for the SSV filter at r = h_e = 2H) through a hashed cell
lookup each, and loads the position of every point in them. Here the points are sorted by cell index
(x fastest), so the cells of one (y, z) row are one contiguous run of the sorted ids. A query walks
the rows the sphere reaches, each cut to the x-range of cells the sphere touches at that row's
distance: two loads of ``first`` and one straight loop per row. Candidates per query: 140 instead of
186 at r = H, 553 instead of 761 at r = 2H (24k dam break, cells of side H).

Measured on the 2-vCPU VM (24k dam break after 2 frames, each pass timed alone, against the tree
before this grid): the neighbour query 23.5 -> 19.3 ms, the SSV pass 118 -> 92 ms; on an H100 at 1M
the neighbour pass 1.73 -> 1.22 ms and SSV 8.9 -> 5.0 ms (docs/performance.md, "The cell grid"). Cells of
side H/2 halve the candidates again (73, 377) but walk 2.8x the rows: slower on the CPU (query 19 -> 26
ms, SSV 90 -> 110 ms) and within noise on the H100; ``cells_per_radius`` keeps the choice open.

Points outside the box are clamped into the edge cells, whose extent is taken to run on to infinity
outward, so the walk stays exact for any position (periodic images, particles past an outflow face),
up to pairs at distance r within float rounding (where W and grad W are zero anyway).

Build (once per step, never inside a captured CUDA graph, like ``HashGrid.build``): cell key per
point, a stable radix sort of (key, index) pairs (so the order is deterministic), per-cell counts,
and an exclusive scan into ``first`` (C + 1 entries, ``first[C] = n``).

Walk loops are ``while`` loops: Warp's CPU code for ``for t in range(a, b)`` with run-time bounds was
slower (the density kernel over the neighbour lists, timed alone: 4.7 ms with range(), 3.8 ms with while).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .passes import range_safe


@wp.struct
class CellGridView:
    """What a kernel needs to walk the grid: ``ids[first[c]:first[c + 1]]`` are the points of cell c."""

    first: wp.array(dtype=wp.int32)
    ids: wp.array(dtype=wp.int32)
    lo: wp.vec3
    cell: float
    inv_cell: float
    dims: wp.vec3i


@wp.func
def cell_coord(v: float, lo: float, inv_cell: float, dim: int) -> int:
    """Cell index of coordinate v along one axis, clamped into [0, dim - 1] (NaN lands in a valid cell)."""
    f = wp.floor((v - lo) * inv_cell)
    f = wp.min(wp.max(f, 0.0), float(dim - 1))
    k = int(f)
    return wp.min(wp.max(k, 0), dim - 1)


@wp.func
def cell_of(g: CellGridView, q: wp.vec3) -> int:
    """Linear cell index (x fastest) of point q."""
    kx = cell_coord(q[0], g.lo[0], g.inv_cell, g.dims[0])
    ky = cell_coord(q[1], g.lo[1], g.inv_cell, g.dims[1])
    kz = cell_coord(q[2], g.lo[2], g.inv_cell, g.dims[2])
    return (kz * g.dims[1] + ky) * g.dims[0] + kx


@wp.func
def axis_gap(v: float, k: int, lo: float, cell: float, dim: int) -> float:
    """Distance from v to cell k's extent along one axis; the edge cells extend to infinity outward."""
    a = lo + float(k) * cell
    gap = float(0.0)
    if k > 0 and v < a:
        gap = a - v
    if k < dim - 1 and v > a + cell:
        gap = v - (a + cell)
    return gap


@wp.func
def row_span(g: CellGridView, q: wp.vec3, radius: float) -> wp.vec4i:
    """The rows a sphere (q, radius) can reach: (ky0, ky1, kz0, kz1), inclusive."""
    return wp.vec4i(
        cell_coord(q[1] - radius, g.lo[1], g.inv_cell, g.dims[1]),
        cell_coord(q[1] + radius, g.lo[1], g.inv_cell, g.dims[1]),
        cell_coord(q[2] - radius, g.lo[2], g.inv_cell, g.dims[2]),
        cell_coord(q[2] + radius, g.lo[2], g.inv_cell, g.dims[2]),
    )


@wp.func
def row_range(g: CellGridView, q: wp.vec3, r2: float, ky: int, kz: int) -> wp.vec2i:
    """Slots [start, end) of ``g.ids`` holding the points of row (ky, kz) within the x-range the sphere touches.

    Empty (start == end) when the row lies wholly outside the sphere of squared radius r2.
    """
    gy = axis_gap(q[1], ky, g.lo[1], g.cell, g.dims[1])
    gz = axis_gap(q[2], kz, g.lo[2], g.cell, g.dims[2])
    rest = r2 - gy * gy - gz * gz
    out = wp.vec2i(0, 0)
    if rest >= 0.0:
        half = wp.sqrt(rest)
        kx0 = cell_coord(q[0] - half, g.lo[0], g.inv_cell, g.dims[0])
        kx1 = cell_coord(q[0] + half, g.lo[0], g.inv_cell, g.dims[0])
        row = (kz * g.dims[1] + ky) * g.dims[0]
        out = wp.vec2i(g.first[row + kx0], g.first[row + kx1 + 1])
    return out


@range_safe
@wp.kernel
def cell_keys(x: wp.array(dtype=wp.vec3), g: CellGridView, keys: wp.array(dtype=wp.int32), values: wp.array(dtype=wp.int32)):
    i = wp.tid()
    keys[i] = cell_of(g, x[i])
    values[i] = i


@wp.kernel
def count_cells(keys: wp.array(dtype=wp.int32), counts: wp.array(dtype=wp.int32)):
    wp.atomic_add(counts, keys[wp.tid()], 1)


MAX_CELLS = 1 << 30  # int32 cell keys and indices: stay well inside 2^31


def cell_layout(lo, hi, radius: float, capacity: int, cells_per_radius: int = 1, max_cells: int | None = None):
    """(cell side, cells per axis) of a grid over the box [lo, hi]: side radius / cells_per_radius, grown by
    1.25x until the cell count is at most ``max_cells`` (default max(64 capacity, 2^20), never above 2^30)."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.maximum(np.asarray(hi, dtype=np.float64), lo)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and math.isfinite(radius) and radius > 0):
        raise ValueError(f"cell grid needs a finite box and a positive radius, got lo={lo}, hi={hi}, radius={radius}")
    if max_cells is None:
        max_cells = max(64 * max(capacity, 1), 1 << 20)
    max_cells = min(max_cells, MAX_CELLS)
    cell = float(radius) / cells_per_radius
    while True:
        dims = tuple(int(math.floor((h - l) / cell)) + 1 for l, h in zip(lo.tolist(), hi.tolist()))
        if math.prod(dims) <= max_cells:  # Python ints: no wrap-around for huge boxes
            return cell, dims
        cell *= 1.25


def estimated_grid_bytes(lo, hi, radius: float, capacity: int, cells_per_radius: int = 1) -> int:
    """Device bytes of a CellGrid over [lo, hi] for ``capacity`` points (the memory pre-check)."""
    _, dims = cell_layout(lo, hi, radius, capacity, cells_per_radius)
    return 4 * (2 * (math.prod(dims) + 1) + 4 * max(capacity, 1))


class CellGrid:
    """Points of a box sorted into cells of side ``cell`` (see the module docstring).

    Parameters
    ----------
    lo, hi : sequence of 3 floats
        The box [m]; points outside it fall into the edge cells.
    radius : float
        The largest query radius [m]; the cell side is ``radius / cells_per_radius``.
    capacity : int
        The most points a build may sort (the key arrays are allocated once).
    max_cells : int, optional
        Upper bound on the cell count; the cell side grows (coarser cells, still exact) to stay under it.
    """

    def __init__(self, lo, hi, radius: float, *, capacity: int, device, cells_per_radius: int = 1, max_cells: int | None = None):
        lo = np.asarray(lo, dtype=np.float64)
        cell, dims = cell_layout(lo, hi, radius, capacity, cells_per_radius, max_cells)
        self.device = device
        self.cell = cell
        self.dims = dims
        self.num_cells = math.prod(dims)
        self.count = 0
        self.first = wp.zeros(self.num_cells + 1, dtype=wp.int32, device=device)
        self.counts = wp.zeros(self.num_cells + 1, dtype=wp.int32, device=device)
        self._key_bits = max(1, self.num_cells.bit_length())  # every key < num_cells < 2^bits
        self.view = CellGridView()
        self.view.first = self.first
        self.view.lo = wp.vec3(*lo.tolist())
        self.view.cell = cell
        self.view.inv_cell = 1.0 / cell
        self.view.dims = wp.vec3i(*self.dims)
        self.capacity = max(capacity, 1)
        self.keys = wp.zeros(2 * self.capacity, dtype=wp.int32, device=device)  # radix sort: 2n of each
        self.values = wp.zeros(2 * self.capacity, dtype=wp.int32, device=device)
        self.view.ids = self.values

    def build(self, x: wp.array) -> None:
        """Sort the points x (all of them) into their cells.

        The key arrays never grow here: a captured graph holds their addresses (through ``view``), so a
        larger build is an error, not a reallocation.
        """
        n = len(x)
        if n > self.capacity:
            raise ValueError(f"cell grid built for {self.capacity} points, asked to sort {n}")
        self.count = n
        if n == 0:
            self.first.zero_()
            return
        wp.launch(cell_keys, dim=n, inputs=[x, self.view, self.keys, self.values], device=self.device)
        wp.utils.radix_sort_pairs(self.keys, self.values, n, 0, self._key_bits)
        self.counts.zero_()
        wp.launch(count_cells, dim=n, inputs=[self.keys, self.counts], device=self.device)
        wp.utils.array_scan(self.counts, self.first, inclusive=False)

    def sorted_ids(self) -> wp.array:
        """The first ``count`` entries of ids: every point, in cell order (a view, valid until the next build)."""
        return self.values[: self.count]
