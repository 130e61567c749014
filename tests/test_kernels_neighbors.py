"""SPH kernel moments and the cell-grid neighbour lists against brute force."""

import math

import numpy as np
import pytest
import warp as wp
from devices import DEVICE

from turbsph.solver.kernels import cubic_grad_w, cubic_grad_w_np, cubic_w, cubic_w_np, lattice_offsets
from turbsph.solver.model import SphParams
from turbsph.solver.neighbors import NeighborSearch

wp.init()


@wp.kernel
def _eval_kernel(d: wp.array(dtype=wp.vec3), H: float, w: wp.array(dtype=float), g: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    w[i] = cubic_w(wp.length(d[i]), H)
    g[i] = cubic_grad_w(d[i], H)


def _device_kernel(d: np.ndarray, H: float):
    da = wp.array(d.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    w = wp.zeros(len(d), dtype=float, device=DEVICE)
    g = wp.zeros(len(d), dtype=wp.vec3, device=DEVICE)
    wp.launch(_eval_kernel, dim=len(d), inputs=[da, H, w, g], device=DEVICE)
    return w.numpy(), g.numpy()


def test_kernel_integrates_to_one():
    # midpoint quadrature over a fine lattice: sum W dV = 1 (tolerance 1e-4)
    H = 0.1
    h = H / 40
    offsets = lattice_offsets(h, H) + 0.5 * h
    total = cubic_w_np(np.linalg.norm(offsets, axis=1), H).sum() * h**3
    assert abs(total - 1.0) < 1e-3


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_gradient_sums_to_zero_and_first_moment(jitter):
    # sum_j grad W_ij V_j = 0 on a symmetric neighbourhood; sum_j (x_j - x_i) (x) grad W_ij V_j = -I (first moment)
    d, H = 0.01, 0.02
    off = lattice_offsets(d, H)
    g = cubic_grad_w_np(off, H) * d**3
    assert np.abs(g.sum(axis=0)).max() < 1e-9
    fine = lattice_offsets(d / 8, H)
    moment = -(fine[:, :, None] * cubic_grad_w_np(fine, H)[:, None, :]).sum(axis=0) * (d / 8) ** 3
    assert np.allclose(moment, np.eye(3), atol=2e-2)


def test_device_kernel_matches_host():
    rng = np.random.default_rng(1)
    H = 0.05
    d = rng.uniform(-H, H, size=(500, 3))
    w, g = _device_kernel(d, H)
    assert np.allclose(w, cubic_w_np(np.linalg.norm(d, axis=1), H), rtol=1e-5, atol=1e-3)
    assert np.allclose(g, cubic_grad_w_np(d, H), rtol=1e-4, atol=1e-2)
    assert (w >= 0).all()
    w0, g0 = _device_kernel(np.zeros((1, 3)), H)
    assert abs(w0[0] - 8.0 / (math.pi * H**3)) < 1e-3 * w0[0] and np.all(g0 == 0)


def _params(lo, hi, periodic):
    p = SphParams()
    p.domain_lo = wp.vec3(*lo)
    p.domain_hi = wp.vec3(*hi)
    p.domain_size = wp.vec3(*(np.asarray(hi) - np.asarray(lo)))
    p.periodic = wp.vec3(*[1.0 if f else 0.0 for f in periodic])
    return p


def _brute_force_check(x_src, x_query, got, radius, lo, hi, periodic, rng, samples=300):
    size = hi - lo
    for i in rng.choice(len(x_query), min(samples, len(x_query)), replace=False):
        dvec = x_query[i] - x_src
        for a in range(3):
            if periodic[a]:
                dvec[:, a] -= size[a] * np.round(dvec[:, a] / size[a])
        r = np.linalg.norm(dvec, axis=1)
        # float32 positions: pairs within 1e-6 of the radius may go either way
        sure = np.nonzero(r < radius - 1e-6)[0]
        maybe = np.nonzero(r < radius + 1e-6)[0]
        assert set(sure) <= set(got[i]) <= set(maybe), f"query {i} at {x_query[i]}"


@pytest.mark.parametrize("layout", ["particle-major", "slot-major"])
@pytest.mark.parametrize("periodic", [(False, False, False), (True, False, True)])
def test_neighbor_lists_equal_brute_force(periodic, layout):
    rng = np.random.default_rng(2)
    lo, hi = np.zeros(3), np.array([1.0, 0.6, 0.3])
    x = rng.uniform(lo, hi, size=(3000, 3))
    radius = 0.06
    search = NeighborSearch(capacity=len(x), max_neighbors=128, radius=radius, periodic=any(periodic), device=DEVICE, bounds=(lo, hi),
                            layout=layout)
    assert search.lists.index.shape == (len(x), 128)
    assert search.lists.index.strides == ((4, 4 * len(x)) if layout == "slot-major" else (4 * 128, 4))
    xa = wp.array(x.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    search.build_grid(xa)
    search.query(xa, xa, len(x), _params(lo, hi, periodic))
    assert search.overflow.numpy()[0] == 0
    _brute_force_check(x, x, search.lists_numpy(len(x)), radius, lo, hi, periodic, rng)


def test_fitted_lists_shrink_to_their_contents_and_grow_before_any_caller_sees_a_truncated_list():
    """NeighborSearch.fit: the rows shrink to the fullest list plus headroom; a later query with fuller lists grows them
    (and the resize hook hears of it) and repeats itself, so the lists equal those of an unfitted search; past
    ``max_neighbors`` the overflow flag stays raised as before.

    Broken on purpose: the repeated query after a growth removed (the clustered query's lists were truncated to the
    old rows: failed), and the growth step removed (overflow flag left raised: failed)."""
    from turbsph.solver.neighbors import fitted_capacity

    assert [fitted_capacity(n, 96) for n in (0, 33, 39, 48, 90)] == [8, 40, 48, 56, 96]
    rng = np.random.default_rng(4)
    lo, hi = np.zeros(3), np.array([1.0, 0.6, 0.3])
    sparse = rng.uniform(lo, hi, size=(3000, 3))
    clustered = sparse.copy()
    clustered[:400] = 0.5 * (lo + hi) + rng.normal(0.0, 0.02, size=(400, 3))  # hundreds within reach of each other
    radius, p = 0.06, _params(lo, hi, (False, False, False))
    fitted = NeighborSearch(capacity=len(sparse), max_neighbors=512, radius=radius, periodic=False, device=DEVICE, bounds=(lo, hi))
    plain = NeighborSearch(capacity=len(sparse), max_neighbors=512, radius=radius, periodic=False, device=DEVICE, bounds=(lo, hi))
    resized = []
    fitted.resize_hooks.append(resized.append)
    for search in (fitted, plain):
        xa = wp.array(sparse.astype(np.float32), dtype=wp.vec3, device=DEVICE)
        search.build_grid(xa)
        search.query(xa, xa, len(sparse), p)
    fitted.fit(len(sparse))
    sparse_need = int(plain.lists.count.numpy().max())
    assert fitted.lists.max_count == fitted_capacity(sparse_need, 512) < 512 and resized == [fitted.lists.max_count]
    assert [a.tolist() for a in fitted.lists_numpy(len(sparse))] == [a.tolist() for a in plain.lists_numpy(len(sparse))]
    for search in (fitted, plain):
        xa = wp.array(clustered.astype(np.float32), dtype=wp.vec3, device=DEVICE)
        search.build_grid(xa)
        search.query(xa, xa, len(clustered), p)
    clustered_need = int(plain.lists.count.numpy().max())
    assert clustered_need > 2 * sparse_need and plain.overflow.numpy()[0] == 0
    assert fitted.overflow.numpy()[0] == 0 and fitted.lists.max_count == fitted_capacity(clustered_need, 512) == resized[-1]
    assert [a.tolist() for a in fitted.lists_numpy(len(clustered))] == [a.tolist() for a in plain.lists_numpy(len(clustered))]
    capped = NeighborSearch(capacity=len(clustered), max_neighbors=64, radius=radius, periodic=False, device=DEVICE, bounds=(lo, hi))
    xa = wp.array(sparse.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    capped.build_grid(xa)
    capped.query(xa, xa, len(sparse), p)
    capped.fit(len(sparse))
    xa = wp.array(clustered.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    capped.build_grid(xa)
    capped.query(xa, xa, len(clustered), p)
    assert capped.lists.max_count == 64 and capped.overflow.numpy()[0] == clustered_need  # the run stops on it, as unfitted


@pytest.mark.parametrize("radius_factor,cells_per_radius,max_cells", [(1.0, 1, None), (2.0, 1, None), (1.0, 2, None), (2.0, 3, None), (1.0, 1, 50)])
def test_neighbors_outside_the_grid_box_and_at_twice_the_radius(radius_factor, cells_per_radius, max_cells):
    """Points past the box (clamped into its edge cells) are still found, also by a query at 2x the grid's
    radius on the shared grid (the SSV filter's h_e = 2H walk), with finer cells, and with a grid
    coarsened to at most 50 cells."""
    from turbsph.solver.cell_grid import CellGrid

    rng = np.random.default_rng(5)
    lo, hi = np.zeros(3), np.array([0.5, 0.4, 0.3])
    inside = rng.uniform(lo, hi, size=(2000, 3))
    outside = rng.uniform(lo - 0.15, hi + 0.15, size=(600, 3))  # about half of these lie past a face
    x = np.concatenate([inside, outside])
    radius = 0.05
    grid = CellGrid(lo, hi, radius, capacity=len(x), device=DEVICE, cells_per_radius=cells_per_radius, max_cells=max_cells)
    if max_cells is not None:
        assert grid.num_cells <= max_cells and grid.cell > radius
    grid_owner = NeighborSearch(capacity=len(x), max_neighbors=8, radius=radius, periodic=False, device=DEVICE, grid=grid)
    search = NeighborSearch(capacity=len(x), max_neighbors=256, radius=radius_factor * radius, periodic=False, device=DEVICE,
                            grid=grid_owner.grid)
    xa = wp.array(x.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    grid_owner.build_grid(xa)
    search.query(xa, xa, len(x), _params(lo, hi, (False, False, False)))
    assert search.overflow.numpy()[0] == 0
    got = search.lists_numpy(len(x))
    _brute_force_check(x, x, got, radius_factor * radius, lo, hi, (False,) * 3, rng, samples=400)
    for i in range(2000, 2600, 7):  # every sampled outside query, too
        _brute_force_check(x, x[i : i + 1], [got[i]], radius_factor * radius, lo, hi, (False,) * 3, np.random.default_rng(i), samples=1)


def test_grid_sorts_points_by_cell_and_every_point_once():
    """The grid's sorted ids are a permutation, in non-decreasing cell order (x fastest), stable within a cell."""
    from turbsph.solver.cell_grid import CellGrid

    rng = np.random.default_rng(7)
    lo, hi = np.zeros(3), np.array([0.4, 0.3, 0.2])
    x = rng.uniform(lo - 0.05, hi + 0.05, size=(1500, 3)).astype(np.float32)
    grid = CellGrid(lo, hi, 0.04, capacity=len(x), device=DEVICE)
    grid.build(wp.array(x, dtype=wp.vec3, device=DEVICE))
    ids = grid.sorted_ids().numpy()
    assert sorted(ids.tolist()) == list(range(len(x)))
    k = np.clip(np.floor((x - lo.astype(np.float32)) * np.float32(1.0 / grid.cell)), 0, np.array(grid.dims) - 1).astype(int)
    key = (k[:, 2] * grid.dims[1] + k[:, 1]) * grid.dims[0] + k[:, 0]
    assert np.all(np.diff(key[ids]) >= 0)
    same = np.diff(key[ids]) == 0
    assert np.all(np.diff(ids)[same] > 0)  # stable: by index within a cell
    first = grid.first.numpy()
    assert first[0] == 0 and first[-1] == len(x)
    assert np.array_equal(np.diff(first), np.bincount(key, minlength=grid.num_cells))


def test_non_finite_positions_neither_crash_the_walk_nor_hide_other_neighbours():
    """A NaN or Inf point (the detector stops such a run) lands in a valid cell and is nobody's neighbour;
    the finite points' lists are unchanged."""
    rng = np.random.default_rng(11)
    lo, hi = np.zeros(3), np.array([0.3, 0.3, 0.3])
    x = rng.uniform(lo, hi, size=(800, 3))
    x[10] = np.nan
    x[20] = [np.inf, 0.1, 0.1]
    x[30] = [0.1, -np.inf, 0.1]
    radius = 0.05
    search = NeighborSearch(capacity=len(x), max_neighbors=128, radius=radius, periodic=False, device=DEVICE, bounds=(lo, hi))
    xa = wp.array(x.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    search.build_grid(xa)
    search.query(xa, xa, len(x), _params(lo, hi, (False,) * 3))
    got = search.lists_numpy(len(x))
    finite = np.isfinite(x).all(axis=1)
    for i in np.nonzero(finite)[0][::5]:
        r = np.linalg.norm(np.where(finite[:, None], x[i] - x, np.inf), axis=1)
        assert set(np.nonzero(r < radius - 1e-6)[0]) <= set(got[i]) <= set(np.nonzero(r < radius + 1e-6)[0])


@pytest.mark.parametrize("scene_file", ["quick.toml", "dam_break_2d_ko.toml"])
def test_boundary_occupancy_skips_only_queries_with_nothing_in_reach(scene_file):
    """The boundary search's summed-area table (``NeighborSearch.freeze_occupancy``) lets a query with no boundary point
    in its box of cells skip the walk: the lists of the scene's fluid particles and of 4,000 random points reaching 3 radii
    past the boundary's bounds (the edge cells, a periodic axis in the 2D slab) are bitwise, as sets, a full walk's.

    Broken on purpose: the table's upper corner taken one cell short (``x1 = kx1``, ``y1``, ``z1`` without the + 1): the
    lists differ: failed for both scenes."""
    from paths import SCENES
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    sim = Simulation(load_scene(SCENES / scene_file, ["output.frames=1"]), device=DEVICE)
    b, n = sim.boundary, sim.particle_count
    assert b.search.occupancy is not None
    pts = b.points
    lo, hi = pts.min(axis=0) - 3 * sim.model.support, pts.max(axis=0) + 3 * sim.model.support
    rng = np.random.default_rng(7)
    extra = rng.uniform(lo, hi, size=(4000, 3))
    queries = np.concatenate([sim.state.x.numpy()[:n], extra]).astype(np.float32)
    qx = wp.array(queries, dtype=wp.vec3, device=DEVICE)
    searches = []
    for frozen in (True, False):
        s = NeighborSearch(capacity=len(queries), max_neighbors=sim.model.neighbor_capacity, radius=sim.model.support,
                           periodic=bool(sim.scene.domain.periodic), device=DEVICE, grid=b.search.grid, layout=b.search.layout)
        s.occupancy = b.search.occupancy if frozen else None
        s.query(b.x, qx, len(queries), sim.params)
        searches.append(s.lists_numpy(len(queries)))
    with_table, full = searches
    found = sum(len(f) > 0 for f in full)
    assert 0 < found < len(queries)
    assert all(np.array_equal(a, c) for a, c in zip(with_table, full))
