"""Neighbour search: a cell grid (solver/cell_grid.py) turned into fixed-capacity neighbour lists.

Lists are built once per step and then read by every pass (density, forces,
each PCISPH iteration, vorticity), so the grid walk and its distance tests
are paid once. Periodic axes are handled here: a particle within H of a
periodic face also queries the grid at its image, and later passes recover the
pair vector with :func:`pair_vector` (minimum image), so no pass needs to know
about periodicity.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import warp as wp

from .cell_grid import CellGrid, CellGridView, cell_coord, row_range, row_span
from .model import BOUNDARY_SELF_NEIGHBORS_AT_2D, FLUID_NEIGHBORS_AT_2D, SphParams, list_capacity  # noqa: F401 (re-exported)
from .passes import Launcher, range_safe


@wp.struct
class NeighborList:
    """Neighbours of n query points: ``index[i, k]`` for k < ``count[i]``.

    ``index`` has shape (n, max_count) in either memory layout (:func:`allocate_index`):
    particle-major (a particle's neighbours contiguous; the CPU) or slot-major (slot k of 32
    consecutive particles contiguous, so a GPU warp reading ``index[i, k]`` makes one coalesced
    load instead of 32 scattered ones; CUDA). Kernels index it the same way in both.
    """

    count: wp.array(dtype=wp.int32)
    index: wp.array2d(dtype=wp.int32)
    max_count: wp.int32


@wp.struct
class SlotGradients:
    """The step's grad W_ij per fluid-list slot and grad W_ib per boundary-list slot (0 in the self slot), where a solver
    keeps them (DFSPH's density pass fills them; they hold from there to the drift): walks compiled with ``cached`` read
    them instead of evaluating the kernel gradient again, bitwise the same. An empty instance where there are none."""

    fluid: wp.array2d(dtype=wp.vec3)
    boundary: wp.array2d(dtype=wp.vec3)


def slot_gradients(cache=None) -> SlotGradients:
    """A :class:`SlotGradients` of ``cache`` = (fluid slots, boundary slots, ...) (a solver's ``gradient_cache``), or empty."""
    out = SlotGradients()
    if cache is not None:
        out.fluid, out.boundary = cache[0], cache[1]
    return out


class SlotGradientCache:
    """The arrays behind a :class:`SlotGradients`: grad W_ij per fluid-list slot, grad W_ib per boundary-list slot (in the
    lists' shapes and layouts) and the walls' sum of V_b grad W_ib per particle; the two per-slot arrays are reallocated
    when their lists are resized (the searches' resize hooks). The density pass fills them
    (solver/density.py ``compute_density_and_gradients``)."""

    def __init__(self, rows: int, fluid, boundary_search, device):
        self.fluid = allocate_index(rows, fluid.lists.max_count, fluid.layout, device, wp.vec3)
        self.boundary = allocate_index(rows, boundary_search.lists.max_count, boundary_search.layout, device, wp.vec3)
        self.boundary_sum = wp.zeros(rows, dtype=wp.vec3, device=device)
        fluid.resize_hooks.append(lambda c: setattr(self, "fluid", allocate_index(rows, c, fluid.layout, device, wp.vec3)))
        boundary_search.resize_hooks.append(lambda c: setattr(self, "boundary", allocate_index(rows, c, boundary_search.layout, device, wp.vec3)))

    @property
    def arrays(self) -> tuple:
        """(fluid slots, boundary slots, the walls' sum): a solver's ``gradient_cache``."""
        return self.fluid, self.boundary, self.boundary_sum

    @staticmethod
    def bytes_per_particle(support_factor: float) -> int:
        """The walls' sum and both lists' slots at their full capacity (the memory estimate's upper bound)."""
        return 12 + 2 * 12 * list_capacity(support_factor)


LAYOUTS = ("particle-major", "slot-major")


def default_layout(device) -> str:
    """Slot-major on CUDA (coalesced warp loads), particle-major on the CPU (one thread walks one row)."""
    return "slot-major" if wp.get_device(device).is_cuda else "particle-major"


def allocate_index(n: int, max_count: int, layout: str, device, dtype=wp.int32) -> wp.array:
    """An (n, max_count) index array (or per-slot values of ``dtype``) in ``layout`` (a transposed view for slot-major).

    Two-dimensional, so n x max_count may exceed 2^31 entries' worth of flat int32 offsets
    (Warp computes a 2-D element's byte offset in 64 bits).
    """
    if layout == "particle-major":
        return wp.zeros((n, max_count), dtype=dtype, device=device)
    if layout == "slot-major":
        return wp.zeros((max_count, n), dtype=dtype, device=device).transpose()
    raise ValueError(f"neighbour-list layout must be one of {LAYOUTS}, not {layout!r}")


@wp.func
def pair_vector(xi: wp.vec3, xj: wp.vec3, p: SphParams) -> wp.vec3:
    """x_i - x_j under the minimum-image convention on periodic axes."""
    d = xi - xj
    if p.periodic[0] > 0.0:
        d = wp.vec3(d[0] - p.domain_size[0] * wp.round(d[0] / p.domain_size[0]), d[1], d[2])
    if p.periodic[1] > 0.0:
        d = wp.vec3(d[0], d[1] - p.domain_size[1] * wp.round(d[1] / p.domain_size[1]), d[2])
    if p.periodic[2] > 0.0:
        d = wp.vec3(d[0], d[1], d[2] - p.domain_size[2] * wp.round(d[2] / p.domain_size[2]))
    return d


@wp.func
def image_needed(s: int, axis: int, xi: wp.vec3, radius: float, p: SphParams) -> bool:
    """Whether shift s in {-1, 0, 1} along ``axis`` can find neighbours of xi."""
    ok = bool(True)
    if s != 0:
        ok = False
        if p.periodic[axis] > 0.0:
            if s < 0 and xi[axis] > p.domain_hi[axis] - radius:
                ok = True
            if s > 0 and xi[axis] < p.domain_lo[axis] + radius:
                ok = True
    return ok


@wp.func
def image_count(use_images: int) -> int:
    """Images a walk visits: the point itself, or all 27 shifts where an axis is periodic.

    Every periodic-aware walk is ``for s in range(image_count(use_images)): if image_active(s, xi, r, p):
    q = xi + image_offset(s, p)`` (only the images within r of a periodic face are walked)."""
    n = int(1)
    if use_images != 0:
        n = 27
    return n


@wp.func
def image_offset(s: int, p: SphParams) -> wp.vec3:
    """Shift of image s in 0..26; s = 0 is the particle itself (no shift)."""
    c = (s + 13) % 27
    return wp.vec3(
        float(c % 3 - 1) * p.domain_size[0], float((c / 3) % 3 - 1) * p.domain_size[1], float(c / 9 - 1) * p.domain_size[2]
    )


@wp.func
def image_active(s: int, xi: wp.vec3, radius: float, p: SphParams) -> bool:
    """Whether image s can hold neighbours of xi within radius (see :func:`image_needed`)."""
    c = (s + 13) % 27
    return (
        image_needed(c % 3 - 1, 0, xi, radius, p)
        and image_needed((c / 3) % 3 - 1, 1, xi, radius, p)
        and image_needed(c / 9 - 1, 2, xi, radius, p)
    )


@wp.func
def box_count(table: wp.array(dtype=wp.int32), dims: wp.vec3i, kx0: int, kx1: int, span: wp.vec4i) -> int:
    """Points in the cells [kx0, kx1] x [span[0], span[1]] x [span[2], span[3]] (inclusive) from the summed-area table
    ``table`` of (dims + 1) entries per axis (x fastest; entry (x, y, z) = points in the cells below x, y and z)."""
    nx = dims[0] + 1
    ny = dims[1] + 1
    x0 = kx0
    x1 = kx1 + 1
    y0 = span[0]
    y1 = span[1] + 1
    z0 = span[2]
    z1 = span[3] + 1
    return (table[(z1 * ny + y1) * nx + x1] - table[(z1 * ny + y1) * nx + x0] - table[(z1 * ny + y0) * nx + x1] + table[(z1 * ny + y0) * nx + x0]
            - table[(z0 * ny + y1) * nx + x1] + table[(z0 * ny + y1) * nx + x0] + table[(z0 * ny + y0) * nx + x1] - table[(z0 * ny + y0) * nx + x0])


@range_safe(per_range_atomics=True)  # its one atomic, the overflow flag, gets one slot per range (NeighborSearch.query)
@wp.kernel
def build_neighbor_list(
    grid: CellGridView,
    source_x: wp.array(dtype=wp.vec3),
    query_x: wp.array(dtype=wp.vec3),
    radius: float,
    p: SphParams,
    use_images: int,
    use_active: int,
    active: wp.array(dtype=wp.int32),
    use_occupancy: int,
    occupancy: wp.array(dtype=wp.int32),
    out: NeighborList,
    overflow: wp.array(dtype=wp.int32),
):
    """Collect every source point within ``radius`` of each query point (periodic images included); with
    ``use_active``, only for query points whose ``active`` entry is non-zero (the others get an empty list); with
    ``use_occupancy``, a query whose box of cells holds no source point (``occupancy``: the summed-area table of a static
    grid's points, :meth:`NeighborSearch.freeze_occupancy`) walks no row."""
    i = wp.tid()
    xi = query_x[i]
    ids = grid.ids
    r2 = radius * radius
    n = int(0)
    searched = image_count(use_images)
    if use_active != 0:
        if active[i] == 0:
            searched = 0
    for s in range(searched):
        if image_active(s, xi, radius, p):
            q = xi + image_offset(s, p)
            span = row_span(grid, q, radius)
            if use_occupancy != 0:
                kx0 = cell_coord(q[0] - radius, grid.lo[0], grid.inv_cell, grid.dims[0])
                kx1 = cell_coord(q[0] + radius, grid.lo[0], grid.inv_cell, grid.dims[0])
                if box_count(occupancy, grid.dims, kx0, kx1, span) == 0:
                    span = wp.vec4i(0, -1, 0, -1)  # no row: nothing within reach
            for kz in range(span[2], span[3] + 1):
                for ky in range(span[0], span[1] + 1):
                    run = row_range(grid, q, r2, ky, kz)
                    t = run[0]
                    while t < run[1]:  # not range(): Warp's CPU code for a run-time range is slower (solver/cell_grid.py)
                        j = ids[t]
                        d = q - source_x[j]
                        if wp.dot(d, d) < r2:
                            if n < out.max_count:
                                out.index[i, n] = j
                            n += 1
                        t += 1
    if n > out.max_count:
        wp.atomic_max(overflow, 0, n)
        n = out.max_count
    out.count[i] = n


@wp.kernel
def fold_overflow(parts: wp.array(dtype=wp.int32), ranges: int, overflow: wp.array(dtype=wp.int32)):
    """overflow[0] = max(overflow[0], parts[:ranges]); the parts back to 0 (after a range launch of the lists)."""
    m = overflow[0]
    for r in range(ranges):
        m = wp.max(m, parts[r])
        parts[r] = 0
    overflow[0] = m


FIT_ROUND = 8  # fitted list capacities are multiples of this


def fitted_capacity(need: int, max_neighbors: int) -> int:
    """List capacity for a fullest list of ``need``: need plus an eighth (at least 4), rounded up to a multiple of
    :data:`FIT_ROUND`, at most ``max_neighbors`` (33 on the rest lattice at H = 2d -> 40; 39 in a dam break's impact -> 48)."""
    want = need + max(4, -(-need // 8))
    return int(min(max_neighbors, -(-want // FIT_ROUND) * FIT_ROUND))


class NeighborSearch:
    """A cell grid over ``source`` points and the neighbour list of ``query`` points.

    Parameters
    ----------
    capacity : int
        Largest number of query points (arrays are allocated once).
    max_neighbors : int
        List capacity per query point (the most a fitted list may grow to, :meth:`fit`); a fuller neighbourhood sets
        ``overflow`` (its own flag: a search never shares it).
    radius : float
        Search radius [m] (the kernel support H).
    periodic : bool
        Whether any axis is periodic (image queries are compiled in at run time).
    bounds : (lo, hi), optional
        The box the source points live in (the domain for fluid, the points' bounds for boundaries);
        points outside it stay found (edge cells), only slower. Needed unless ``grid`` is given.
    source_capacity : int, optional
        Source points the grid is first sized for (default: ``capacity``).
    cells_per_radius : int
        Grid cells per ``radius`` (solver/cell_grid.py).
    grid : CellGrid, optional
        Share another search's grid instead of allocating one.
    layout : str, optional
        Memory layout of the lists (:data:`LAYOUTS`); default :func:`default_layout` of the device.
    launch : Launcher, optional
        Runs the list query (in index ranges on the CPU, solver/passes.py); default ``Launcher(device)``.
    """

    def __init__(self, *, capacity: int, max_neighbors: int, radius: float, periodic: bool, device, bounds=None,
                 source_capacity: int | None = None, cells_per_radius: int = 1, grid: CellGrid | None = None,
                 layout: str | None = None, launch: Launcher | None = None):
        self.radius = float(radius)
        self.use_images = 1 if periodic else 0
        self.device = device
        self.launch = launch if launch is not None else Launcher(device)
        if grid is None:  # else: query an existing grid (built by its owner)
            if bounds is None:
                raise ValueError("NeighborSearch needs bounds=(lo, hi) or a grid to share")
            grid = CellGrid(bounds[0], bounds[1], self.radius, capacity=source_capacity or capacity, device=device,
                            cells_per_radius=cells_per_radius)
        self.grid = grid
        self.lists = NeighborList()
        self.lists.count = wp.zeros(max(capacity, 1), dtype=wp.int32, device=device)
        self.layout = default_layout(device) if layout is None else layout
        self.lists.index = allocate_index(max(capacity, 1), max_neighbors, self.layout, device)
        self.lists.max_count = max_neighbors
        self.rows = max(capacity, 1)
        self.max_neighbors = max_neighbors  # the most a list may hold: a fuller neighbourhood is an overflow
        self.fitting = False  # lists sized to their contents, grown on demand (:meth:`fit`)
        self.resize_hooks: list[Callable[[int], None]] = []  # called with the new slots per row (max_count) after a resize
        self._last_query = None  # the arguments of the last query (a resize repeats it)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)
        self._no_mask = None  # the kernel's active array where a query has none (made at the first query)
        self.occupancy = None  # the summed-area table of a static grid's points (freeze_occupancy)
        # range launches: range r raises its own flag (CPU atomics are not atomic across threads), folded after
        self._overflow_parts = wp.zeros(self.launch.max_ranges, dtype=wp.int32, device=device)
        self._overflow_views = [self._overflow_parts[r : r + 1] for r in range(self.launch.max_ranges)]

    def build_grid(self, source_x: wp.array) -> None:
        self.grid.build(source_x)

    def freeze_occupancy(self) -> None:
        """For a grid that is built once (the boundary's): the summed-area table of its points per cell, so that a query
        whose reach holds no point skips its rows (most fluid particles in a tank are far from every wall). Exact: the
        box tested is the one the walk's rows and x-ranges lie in (the same ``cell_coord`` calls)."""
        nx, ny, nz = (int(v) for v in self.grid.dims)
        first = self.grid.first.numpy().astype(np.int64)
        counts = (first[1:] - first[:-1]).reshape(nz, ny, nx)
        table = np.zeros((nz + 1, ny + 1, nx + 1), dtype=np.int64)
        table[1:, 1:, 1:] = counts.cumsum(0).cumsum(1).cumsum(2)
        self.occupancy = wp.array(table.ravel().astype(np.int32), dtype=wp.int32, device=self.device)

    def query(self, source_x: wp.array, query_x: wp.array, n_query: int, params: SphParams, block_dim: int = 256,
              active: wp.array | None = None) -> None:
        """The lists of the first ``n_query`` query points; with ``active`` (int32 per query point) only of those whose
        entry is non-zero, the others' lists left empty."""
        if self._no_mask is None:
            self._no_mask = wp.zeros(1, dtype=wp.int32, device=self.device)
        self._last_query = (source_x, query_x, n_query, params, block_dim, active)
        if not self.fitting:
            self._query(*self._last_query)
            return
        earlier = int(self.overflow.numpy()[0])  # raised before (past max_neighbors): the health check stops the run on it
        self._query(*self._last_query)
        need = int(self.overflow.numpy()[0])
        if need > 0 and earlier == 0 and self.lists.max_count < self.max_neighbors:
            self.overflow.zero_()
            self._resize(fitted_capacity(need, self.max_neighbors))
            self._query(*self._last_query)  # above max_neighbors it overflows again: the health check stops the run

    def fit(self, n_query: int) -> None:
        """Size the lists to the fullest of the last query's ``n_query`` lists plus headroom (:func:`fitted_capacity`),
        repeat that query into them, and from then on grow them whenever a query finds a fuller list (that query is
        repeated into the larger lists before it returns, so no caller sees a truncated list), up to ``max_neighbors``.

        For the CPU's host loop: one thread walks one row, and rows the size of what they hold keep the walked arrays
        (lists and per-slot caches) in cache; on the DFSPH dam break at 24k the step took 0.61-0.67x the time of
        96-slot rows (docs/performance.md, "Fitted neighbour lists"). Not for captured graphs (a resize moves the arrays they hold).
        The lists' contents are those of unfitted lists, so results are bitwise the same."""
        self.fitting = True
        queried = self._last_query is not None and n_query > 0
        need = int(self.lists.count.numpy()[:n_query].max()) if queried else 0
        if int(self.overflow.numpy()[0]) == 0:
            self._resize(fitted_capacity(need, self.max_neighbors))
            if queried:
                self._query(*self._last_query)

    def _resize(self, max_count: int) -> None:
        if max_count == self.lists.max_count:
            return
        if wp.get_device(self.device).is_capturing:
            raise RuntimeError("NeighborSearch: lists cannot be resized while a graph is captured (it holds their arrays)")
        self.lists.index = allocate_index(self.rows, max_count, self.layout, self.device)
        self.lists.max_count = max_count
        for hook in self.resize_hooks:
            hook(max_count)

    def _query(self, source_x, query_x, n_query, params, block_dim, active) -> None:
        mask = [0, self._no_mask] if active is None else [1, active]
        occupancy = [0, self._no_mask] if self.occupancy is None else [1, self.occupancy]
        head = [self.grid.view, source_x, query_x, self.radius, params, self.use_images, *mask, *occupancy, self.lists]
        ranges = self.launch.ranges(build_neighbor_list, n_query,
                                    lambda r, n: [*head, self.overflow if n == 1 else self._overflow_views[r]], block_dim)
        if ranges > 1:
            wp.launch(fold_overflow, dim=1, inputs=[self._overflow_parts, ranges, self.overflow], device=self.device)

    def lists_numpy(self, n: int) -> list[np.ndarray]:
        """Host copy of the lists (tests and diagnostics only)."""
        count = self.lists.count.numpy()[:n]
        index = self.lists.index.numpy()
        return [np.sort(index[i, : count[i]]) for i in range(n)]
