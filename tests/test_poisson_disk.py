"""Parallel Poisson-disk sampler of the instant kernels (solver/turbulence/poisson_disk.py).

All on the CPU device. Measured numbers quoted in comments come from these
exact set-ups (warp-lang 1.19.0, CPU) and are deterministic for the seeds used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import warp as wp

from turbsph.solver.turbulence.poisson_disk import PoissonDiskSampler

from devices import DEVICE
SPACING = 0.02  # particle lattice spacing
VOXEL = 0.04  # occupancy voxel (about a hash-grid cell)
R = 0.06  # minimum distance between samples
LO, HI = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)


def lattice(lo, hi, s=SPACING):
    axes = [np.arange(a + 0.5 * s, b, s) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)


def sphere_points(centre, radius, s=SPACING):
    c = np.asarray(centre, dtype=np.float32)
    g = lattice(c - radius, c + radius, s)
    return g[np.linalg.norm(g - c, axis=1) <= radius]


def run(points, *, r=R, voxel=VOXEL, capacity=100_000, seed=None, lo=LO, hi=HI, **kw):
    ps = PoissonDiskSampler(lo=lo, hi=hi, min_distance=r, voxel_size=voxel, capacity=capacity, device=DEVICE, **kw)
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    arr = wp.array(pts if len(pts) else np.zeros((1, 3), np.float32), dtype=wp.vec3, device=DEVICE)
    ps.sample(arr, len(pts), seed=seed)
    return ps, ps.samples_numpy()


def host_occupancy(points, voxel=VOXEL, lo=LO, hi=HI):
    """Set of occupied voxel indices, computed on the host (x, y, z index triples)."""
    p = np.asarray(points, dtype=np.float64)
    lo_a, hi_a = np.asarray(lo), np.asarray(hi)
    inside = np.all((p >= lo_a) & (p < hi_a), axis=1)
    idx = np.floor((p[inside] - lo_a) / voxel).astype(np.int64)
    return {tuple(v) for v in idx}


def min_dist_to(samples, queries, chunk=512):
    best = np.full(len(queries), np.inf)
    for c in range(0, len(samples), chunk):
        d2 = ((queries[:, None, :] - samples[None, c : c + chunk, :]) ** 2).sum(-1).min(1)
        best = np.minimum(best, d2)
    return np.sqrt(best)


def occupied_volume(points, voxel=VOXEL):
    return len(host_occupancy(points, voxel)) * voxel**3


BOX_POINTS = lattice((0.1, 0.1, 0.1), (0.86, 0.86, 0.86))  # 38^3 = 54,872 particles


@pytest.fixture(scope="module")
def box_run():
    return run(BOX_POINTS, seed=1)


def test_min_distance(box_run):
    _, s = box_run
    assert 1000 < len(s) < 5000
    s64 = s.astype(np.float64)
    d2 = ((s64[:, None, :] - s64[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    assert np.sqrt(d2.min()) >= R * (1.0 - 1e-5)


def test_samples_only_in_occupied_voxels(box_run):
    ps, s = box_run
    occ = host_occupancy(BOX_POINTS)
    # the device occupancy grid equals the host one (flattened x fastest)
    dev = ps.voxel_occupied.numpy().reshape(ps.voxel_dims[::-1])  # (z, y, x)
    dev_set = {tuple(v[::-1]) for v in np.argwhere(dev)}
    assert dev_set == occ
    idx = np.floor(s.astype(np.float64) / VOXEL).astype(np.int64)
    assert all(tuple(v) in occ for v in idx)
    assert np.all(s >= 0.0) and np.all(s < 1.0)


def test_near_maximal(box_run):
    """Few spots in the occupied voxels are left where another sample would fit.

    Measured with the defaults (8 darts x 2 rounds), seeds 0..4: 0.045% ..
    0.09% (0.075% for seed 1) of 20,000 uniform points in the occupied voxels
    are farther than r from every sample.
    """
    _, s = box_run
    occ = np.array(sorted(host_occupancy(BOX_POINTS)), dtype=np.float64)
    rng = np.random.default_rng(7)
    q = (occ[rng.integers(0, len(occ), 20_000)] + rng.random((20_000, 3))) * VOXEL
    empty = float((min_dist_to(s.astype(np.float64), q) > R).mean())
    assert empty < 0.01, empty


def test_density(box_run):
    """Sample count against volume / (4/3 pi (r/2)^3), i.e. the packing fraction phi.

    Maximal Poisson-disk sampling in 3D (random sequential addition at
    saturation) has phi ~= 0.384 in the bulk, so the 0.5..0.8 range sometimes
    quoted cannot be reached by random Poisson-disk sampling. Measured here:
    1745 samples in the 0.512 occupied volume (3408 per unit volume at r=0.06),
    phi = 0.385 over the occupied volume (the samples' r/2 balls stick out of
    the region at its faces, which lifts it above the bulk value), and
    phi = 0.351 in the bulk (samples and volume of the interior only, r=0.05).
    """
    _, s = box_run
    ball = 4.0 / 3.0 * math.pi * (0.5 * R) ** 3
    phi = len(s) * ball / occupied_volume(BOX_POINTS)
    assert 0.33 < phi < 0.45, phi

    big_r = 0.05
    _, sb = run(lattice(LO, HI), r=big_r, seed=3)
    inner = np.all((sb > 0.2) & (sb < 0.8), axis=1).sum()
    phi_bulk = inner * 4.0 / 3.0 * math.pi * (0.5 * big_r) ** 3 / 0.6**3
    assert 0.30 < phi_bulk < 0.39, phi_bulk


def test_determinism():
    _, a = run(BOX_POINTS, seed=5)
    _, b = run(BOX_POINTS, seed=5)
    _, c = run(BOX_POINTS, seed=6)
    np.testing.assert_array_equal(a, b)
    assert len(a) != len(c) or not np.array_equal(a, c)

    # the constructor seed is the default for sample(); the arrays are reused
    ps = PoissonDiskSampler(lo=LO, hi=HI, min_distance=R, voxel_size=VOXEL, capacity=100_000, device=DEVICE, seed=5)
    pts = wp.array(BOX_POINTS, dtype=wp.vec3, device=DEVICE)
    samples_ptr = ps.samples.ptr
    ps.sample(pts, len(BOX_POINTS), seed=6)
    ps.sample(pts, len(BOX_POINTS))
    np.testing.assert_array_equal(ps.samples_numpy(), a)
    assert ps.samples.ptr == samples_ptr


def test_empty_and_outside_input():
    ps, s = run(np.zeros((0, 3)))
    assert len(s) == 0 and int(ps.count.numpy()[0]) == 0 and int(ps.overflow.numpy()[0]) == 0

    # points outside [lo, hi) (including exactly hi) and NaNs are ignored
    bad = np.array([[-0.1, 0.5, 0.5], [1.0, 0.5, 0.5], [0.5, 2.0, 0.5], [np.nan, 0.5, 0.5]], np.float32)
    _, s = run(bad)
    assert len(s) == 0

    # a sampler reused after a full call is cleared by an empty one
    ps = PoissonDiskSampler(lo=LO, hi=HI, min_distance=R, voxel_size=VOXEL, capacity=100_000, device=DEVICE)
    pts = wp.array(BOX_POINTS, dtype=wp.vec3, device=DEVICE)
    ps.sample(pts, len(BOX_POINTS))
    assert int(ps.count.numpy()[0]) > 0
    ps.sample(pts, 0)
    assert int(ps.count.numpy()[0]) == 0


def test_box_vs_sphere():
    centre, radius = (0.5, 0.5, 0.5), 0.35
    pts = sphere_points(centre, radius)
    _, s = run(pts, seed=2)
    occ = host_occupancy(pts)
    idx = np.floor(s.astype(np.float64) / VOXEL).astype(np.int64)
    assert all(tuple(v) in occ for v in idx)
    # all samples within the voxelised sphere (at most one voxel diagonal out)
    assert np.linalg.norm(s - np.asarray(centre), axis=1).max() <= radius + math.sqrt(3) * VOXEL
    ball = 4.0 / 3.0 * math.pi * (0.5 * R) ** 3
    phi = len(s) * ball / occupied_volume(pts)
    assert 0.33 < phi < 0.45, phi  # measured 0.406 (705 samples)
    # the sphere holds fewer samples than its bounding box
    _, sb = run(lattice((0.15, 0.15, 0.15), (0.85, 0.85, 0.85)), seed=2)
    ratio = len(s) / len(sb)  # measured 0.537 against a volume ratio of 0.526
    assert abs(ratio - occupied_volume(pts) / occupied_volume(lattice((0.15,) * 3, (0.85,) * 3))) < 0.06, ratio


def test_linear_scaling():
    """Doubling the particle box doubles the samples within 15 %.

    Measured ratio 1.88: a little under 2 because samples are denser near the
    region's faces and the doubled slab has less face per volume.
    """
    small = lattice((0.1, 0.1, 0.1), (0.9, 0.5, 0.5))
    large = lattice((0.1, 0.1, 0.1), (0.9, 0.9, 0.5))
    assert abs(len(large) / len(small) - 2.0) < 1e-9
    _, a = run(small, seed=4)
    _, b = run(large, seed=4)
    ratio = len(b) / len(a)
    assert abs(ratio - 2.0) < 0.15 * 2.0, ratio


def test_overflow_keeps_cell_order():
    ps_full, full = run(BOX_POINTS, seed=9)
    cap = len(full) // 2
    ps, part = run(BOX_POINTS, seed=9, capacity=cap)
    assert len(part) == cap
    assert int(ps.overflow.numpy()[0]) == 1 and int(ps_full.overflow.numpy()[0]) == 0
    assert int(ps.total.numpy()[0]) == len(full)
    np.testing.assert_array_equal(part, full[:cap])


def test_more_darts_fill_more():
    """More darts or rounds leave fewer gaps and give more samples."""
    _, a = run(BOX_POINTS, seed=1, attempts=2, rounds=1)
    _, b = run(BOX_POINTS, seed=1, attempts=8, rounds=2)
    assert len(b) > len(a)
