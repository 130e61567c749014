"""Parallel Poisson-disk sampling of the fluid volume for instant kernels.

Section 4.2 of "Simulating Water Turbulence in Particle Fluids" places, every
frame, *instant kernels* of radius h_L in the volume occupied by the fluid
particles with a fast Poisson-disk sampling that keeps a user-given minimum
distance between kernels. Section 4.3 asks for this to run in O(N), in
parallel, on the device. This module does it with the phase-grouped parallel
dart throwing of Wei, "Parallel Poisson disk sampling", ACM TOG 27(3), 2008:

1. **Occupancy.** A dense voxel grid of edge ``voxel_size`` covers the box
   ``[lo, hi)``. One thread per particle writes 1 into the voxel that holds it
   (a plain write; every writer writes the same value). The paper marks the
   hash-grid voxels that hold at least one particle; pass the hash-grid cell
   size as ``voxel_size`` to get the same set. Points outside ``[lo, hi)``
   (and non-finite points) are ignored.
2. **Background grid.** A second dense grid of cells of edge
   ``r / sqrt(3)`` (r = ``min_distance``) covers the same box, so that a cell's
   diagonal is r and a cell holds at most one sample. A cell is *active* if any
   part of it overlaps an occupied voxel. A dart is accepted only if it lies in
   an occupied voxel and inside ``[lo, hi)``, so every sample lies in an
   occupied voxel, also in cells that are only partly covered.
3. **Phases.** Two samples closer than r are at most 2 cells apart along every
   axis (3 cells apart means a gap of at least 2 r/sqrt(3) > r along that axis),
   so the conflict test looks at the 5x5x5 cells around a dart, and cells whose
   indices are congruent modulo 3 on every axis (one of 27 phases) can never
   conflict with each other: one launch per phase lets all of its cells throw
   at once without locks or races (a cell's 5x5x5 neighbourhood holds no other
   cell of its phase, so no thread reads what another thread of its launch
   writes). In its phase every empty active cell throws up to ``attempts``
   uniform darts inside itself, from ``wp.rand_init(seed, cell + round *
   n_cells)``, and keeps the first one that is at least r from every sample in
   its 5x5x5 neighbourhood. All 27 phases are repeated for ``rounds`` rounds.
4. **Compaction.** An exclusive prefix sum (``wp.utils.array_scan``) over the
   per-cell "has a sample" flags gives every sample its slot, so
   ``samples[:count]`` is in cell order (x fastest, then y, then z) and the
   output is bit-for-bit deterministic for a given seed, input and device,
   whatever the thread scheduling (CPU and CUDA may differ in the last bits
   of float arithmetic, so they are not promised to agree with each other). Samples past ``capacity`` are dropped and
   ``overflow[0]`` is set to 1; ``total[0]`` holds the uncapped number.

Cost. The dart work is proportional to (active cells) x ``attempts`` x
``rounds`` x 125 neighbour cells, a fixed constant per cell, with no pair
tests beyond that neighbourhood; with a fixed ratio of r to the particle
spacing the active cells are proportional to the particle count N, so the
sampler is O(N). Marking is O(N). Besides that, every launch touches each cell
of the dense box grid once for an "is it active and empty" test, and the
activity test of a cell reads the voxels under it ((r / (sqrt(3) voxel) + 2)^3
of them at most): O(box cells), a cheap memory pass, as in any dense-grid
method. Per call there are 27 x ``rounds`` + 4 launches, two memsets and one
scan, none of which reads back to the host, so ``sample`` is meant to be
capturable in a CUDA graph (the kernels compile for sm_90 through NVRTC; a
run on a GPU has not been made yet).

The result is a near-maximal Poisson-disk set, not a strictly maximal one:
with the defaults (8 darts, 2 rounds) under 0.1 % of the occupied volume is
still farther than r from every sample. Maximal sampling of 3D space (random
sequential addition at saturation) packs spheres of radius r/2 to a volume
fraction of about 0.38; with the defaults the bulk of a large box reaches about
0.35, and a whole region somewhat more, since the r/2 balls of samples near its
faces stick out (see ``tests/test_poisson_disk.py`` for the measured numbers).
More ``attempts`` or ``rounds`` give a little more.

Stand-alone: plain Warp and NumPy, nothing from the rest of the solver.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

__all__ = ["PoissonDiskSampler"]

_INT32_MAX = 2**31 - 1


@wp.func
def _cell_linear(i: int, j: int, k: int, n: wp.vec3i) -> int:
    return i + n[0] * (j + n[1] * k)


@wp.func
def _voxel_of(x: wp.vec3, lo: wp.vec3, voxel_size: float, nv: wp.vec3i) -> wp.vec3i:
    i = wp.clamp(int(wp.floor((x[0] - lo[0]) / voxel_size)), 0, nv[0] - 1)
    j = wp.clamp(int(wp.floor((x[1] - lo[1]) / voxel_size)), 0, nv[1] - 1)
    k = wp.clamp(int(wp.floor((x[2] - lo[2]) / voxel_size)), 0, nv[2] - 1)
    return wp.vec3i(i, j, k)


@wp.func
def _inside(x: wp.vec3, lo: wp.vec3, hi: wp.vec3) -> bool:
    # Written so that NaN compares false and is therefore outside.
    return (
        x[0] >= lo[0]
        and x[0] < hi[0]
        and x[1] >= lo[1]
        and x[1] < hi[1]
        and x[2] >= lo[2]
        and x[2] < hi[2]
    )


@wp.kernel
def _mark_voxels(
    points: wp.array(dtype=wp.vec3),
    lo: wp.vec3,
    hi: wp.vec3,
    voxel_size: float,
    nv: wp.vec3i,
    occupied: wp.array(dtype=wp.int32),
):
    tid = wp.tid()
    x = points[tid]
    if _inside(x, lo, hi):
        v = _voxel_of(x, lo, voxel_size, nv)
        occupied[_cell_linear(v[0], v[1], v[2], nv)] = 1


@wp.kernel
def _mark_active_cells(
    occupied: wp.array(dtype=wp.int32),
    lo: wp.vec3,
    cell_edge: float,
    voxel_size: float,
    nc: wp.vec3i,
    nv: wp.vec3i,
    active: wp.array(dtype=wp.int32),
    has_sample: wp.array(dtype=wp.int32),
):
    i, j, k = wp.tid()
    c = _cell_linear(i, j, k, nc)
    has_sample[c] = 0
    cell_lo = lo + wp.vec3(float(i), float(j), float(k)) * cell_edge
    cell_hi = cell_lo + wp.vec3(cell_edge, cell_edge, cell_edge)
    v0 = _voxel_of(cell_lo, lo, voxel_size, nv)
    v1 = _voxel_of(cell_hi, lo, voxel_size, nv)
    a = int(0)
    for vk in range(v0[2], v1[2] + 1):
        for vj in range(v0[1], v1[1] + 1):
            for vi in range(v0[0], v1[0] + 1):
                if occupied[_cell_linear(vi, vj, vk, nv)] != 0:
                    a = 1
    active[c] = a


@wp.func
def _far_from_samples(
    x: wp.vec3,
    has_sample: wp.array(dtype=wp.int32),
    cell_sample: wp.array(dtype=wp.vec3),
    i0: int,
    i1: int,
    j0: int,
    j1: int,
    k0: int,
    k1: int,
    nc: wp.vec3i,
    r2: float,
) -> bool:
    """Whether x is at least sqrt(r2) from every sample in cells [i0..i1]x[j0..j1]x[k0..k1]."""
    for nk in range(k0, k1 + 1):
        for nj in range(j0, j1 + 1):
            for ni in range(i0, i1 + 1):
                n = _cell_linear(ni, nj, nk, nc)
                if has_sample[n] != 0:
                    d = cell_sample[n] - x
                    if wp.dot(d, d) < r2:
                        return False
    return True


@wp.kernel
def _throw_darts(
    occupied: wp.array(dtype=wp.int32),
    active: wp.array(dtype=wp.int32),
    has_sample: wp.array(dtype=wp.int32),
    cell_sample: wp.array(dtype=wp.vec3),
    lo: wp.vec3,
    hi: wp.vec3,
    cell_edge: float,
    voxel_size: float,
    nc: wp.vec3i,
    nv: wp.vec3i,
    phase: wp.vec3i,
    r2: float,
    attempts: int,
    seed: int,
    rng_offset: int,
):
    ti, tj, tk = wp.tid()
    i = 3 * ti + phase[0]
    j = 3 * tj + phase[1]
    k = 3 * tk + phase[2]
    if i >= nc[0] or j >= nc[1] or k >= nc[2]:
        return
    c = _cell_linear(i, j, k, nc)
    if active[c] == 0 or has_sample[c] != 0:
        return
    state = wp.rand_init(seed, c + rng_offset)
    cell_lo = lo + wp.vec3(float(i), float(j), float(k)) * cell_edge
    i0 = wp.max(i - 2, 0)
    i1 = wp.min(i + 2, nc[0] - 1)
    j0 = wp.max(j - 2, 0)
    j1 = wp.min(j + 2, nc[1] - 1)
    k0 = wp.max(k - 2, 0)
    k1 = wp.min(k + 2, nc[2] - 1)
    for _a in range(attempts):
        # Draw all three numbers every attempt so the stream does not depend
        # on which earlier darts were rejected for which reason.
        u = wp.vec3(wp.randf(state), wp.randf(state), wp.randf(state))
        x = cell_lo + u * cell_edge
        if not _inside(x, lo, hi):
            continue
        v = _voxel_of(x, lo, voxel_size, nv)
        if occupied[_cell_linear(v[0], v[1], v[2], nv)] == 0:
            continue
        ok = _far_from_samples(x, has_sample, cell_sample, i0, i1, j0, j1, k0, k1, nc, r2)
        if ok:
            cell_sample[c] = x
            has_sample[c] = 1
            return


@wp.kernel
def _compact(
    has_sample: wp.array(dtype=wp.int32),
    slot: wp.array(dtype=wp.int32),
    cell_sample: wp.array(dtype=wp.vec3),
    capacity: int,
    samples: wp.array(dtype=wp.vec3),
    overflow: wp.array(dtype=wp.int32),
):
    c = wp.tid()
    if has_sample[c] != 0:
        s = slot[c]
        if s < capacity:
            samples[s] = cell_sample[c]
        else:
            overflow[0] = 1


@wp.kernel
def _finish_count(
    has_sample: wp.array(dtype=wp.int32),
    slot: wp.array(dtype=wp.int32),
    n_cells: int,
    capacity: int,
    total: wp.array(dtype=wp.int32),
    count: wp.array(dtype=wp.int32),
):
    t = slot[n_cells - 1] + has_sample[n_cells - 1]
    total[0] = t
    count[0] = wp.min(t, capacity)


def _grid_dims(extent: np.ndarray, edge: float) -> tuple[int, int, int]:
    return tuple(max(1, int(math.ceil(float(e) / edge - 1e-9))) for e in extent)


class PoissonDiskSampler:
    """Near-maximal Poisson-disk samples in the voxels occupied by particles.

    Parameters
    ----------
    lo, hi:
        Corners of the box covered by both dense grids; only points and samples
        in ``[lo, hi)`` count.
    min_distance:
        r, the smallest distance allowed between two samples.
    voxel_size:
        Edge of the occupancy voxels (the paper uses the hash-grid cells).
    capacity:
        Length of ``samples``; samples beyond it are dropped and ``overflow[0]``
        becomes 1.
    device:
        Warp device for every array and launch.
    attempts, rounds:
        Darts per empty active cell per round, and the number of passes over
        all 27 phases.
    seed:
        Default seed of :meth:`sample`. The same seed and the same points give
        the same samples; pass e.g. the frame number to get fresh ones.

    After :meth:`sample`, ``samples[:count[0]]`` holds the samples in cell order,
    ``total[0]`` the number before capping and ``overflow[0]`` whether any was
    dropped. ``voxel_occupied`` and ``cell_active`` (flattened, x fastest) are
    left for inspection.
    """

    def __init__(
        self,
        *,
        lo,
        hi,
        min_distance: float,
        voxel_size: float,
        capacity: int,
        device,
        attempts: int = 8,
        rounds: int = 2,
        seed: int = 0,
    ):
        lo_np = np.asarray(lo, dtype=np.float64).reshape(3)
        hi_np = np.asarray(hi, dtype=np.float64).reshape(3)
        if not np.all(hi_np > lo_np):
            raise ValueError(f"need hi > lo on every axis, got lo={lo_np}, hi={hi_np}")
        if not (min_distance > 0.0 and math.isfinite(min_distance)):
            raise ValueError(f"min_distance must be positive, got {min_distance}")
        if not (voxel_size > 0.0 and math.isfinite(voxel_size)):
            raise ValueError(f"voxel_size must be positive, got {voxel_size}")
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        if attempts < 1 or rounds < 1:
            raise ValueError("attempts and rounds must be >= 1")

        self.device = wp.get_device(device)
        self.lo = wp.vec3(*lo_np)
        self.hi = wp.vec3(*hi_np)
        self.min_distance = float(min_distance)
        self.voxel_size = float(voxel_size)
        self.cell_edge = self.min_distance / math.sqrt(3.0)
        self.capacity = int(capacity)
        self.attempts = int(attempts)
        self.rounds = int(rounds)
        self.seed = int(seed)

        extent = hi_np - lo_np
        self.cell_dims = _grid_dims(extent, self.cell_edge)
        self.voxel_dims = _grid_dims(extent, self.voxel_size)
        self.n_cells = int(np.prod(self.cell_dims))
        self.n_voxels = int(np.prod(self.voxel_dims))
        if self.n_cells * self.rounds > _INT32_MAX or self.n_voxels > _INT32_MAX:
            raise ValueError(
                f"grid too large for int32 indexing: {self.cell_dims} cells x {self.rounds} rounds, "
                f"{self.voxel_dims} voxels"
            )
        self._nc = wp.vec3i(*self.cell_dims)
        self._nv = wp.vec3i(*self.voxel_dims)
        self._phase_dims = tuple((n + 2) // 3 for n in self.cell_dims)

        d = self.device
        self.voxel_occupied = wp.zeros(self.n_voxels, dtype=wp.int32, device=d)
        self.cell_active = wp.zeros(self.n_cells, dtype=wp.int32, device=d)
        self._has_sample = wp.zeros(self.n_cells, dtype=wp.int32, device=d)
        self._slot = wp.zeros(self.n_cells, dtype=wp.int32, device=d)
        self._cell_sample = wp.zeros(self.n_cells, dtype=wp.vec3, device=d)
        self.samples = wp.zeros(self.capacity, dtype=wp.vec3, device=d)
        self.count = wp.zeros(1, dtype=wp.int32, device=d)
        self.total = wp.zeros(1, dtype=wp.int32, device=d)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=d)

    def sample(self, points: wp.array, n_points: int, *, seed: int | None = None) -> None:
        """Fill ``self.samples[:count]`` (vec3) and ``self.count`` on the device.

        ``points[:n_points]`` are the particle positions (``wp.vec3``, on the
        sampler's device). Nothing is read back to the host.
        """
        d = self.device
        n_points = int(n_points)
        if n_points < 0 or (n_points > 0 and n_points > points.shape[0]):
            raise ValueError(f"n_points={n_points} out of range for {points.shape[0]} points")
        s = (self.seed if seed is None else int(seed)) & 0x7FFFFFFF
        lo, hi, nc, nv = self.lo, self.hi, self._nc, self._nv

        self.voxel_occupied.zero_()
        self.overflow.zero_()
        if n_points > 0:
            wp.launch(
                _mark_voxels,
                dim=n_points,
                inputs=[points, lo, hi, self.voxel_size, nv],
                outputs=[self.voxel_occupied],
                device=d,
            )
        wp.launch(
            _mark_active_cells,
            dim=self.cell_dims,
            inputs=[self.voxel_occupied, lo, self.cell_edge, self.voxel_size, nc, nv],
            outputs=[self.cell_active, self._has_sample],
            device=d,
        )
        r2 = self.min_distance * self.min_distance
        for rnd in range(self.rounds):
            for pk in range(3):
                for pj in range(3):
                    for pi in range(3):
                        wp.launch(
                            _throw_darts,
                            dim=self._phase_dims,
                            inputs=[
                                self.voxel_occupied,
                                self.cell_active,
                                self._has_sample,
                                self._cell_sample,
                                lo,
                                hi,
                                self.cell_edge,
                                self.voxel_size,
                                nc,
                                nv,
                                wp.vec3i(pi, pj, pk),
                                r2,
                                self.attempts,
                                s,
                                rnd * self.n_cells,
                            ],
                            device=d,
                        )
        wp.utils.array_scan(self._has_sample, self._slot, inclusive=False)
        wp.launch(
            _compact,
            dim=self.n_cells,
            inputs=[self._has_sample, self._slot, self._cell_sample, self.capacity],
            outputs=[self.samples, self.overflow],
            device=d,
        )
        wp.launch(
            _finish_count,
            dim=1,
            inputs=[self._has_sample, self._slot, self.n_cells, self.capacity],
            outputs=[self.total, self.count],
            device=d,
        )

    def samples_numpy(self) -> np.ndarray:
        """Host copy of ``samples[:count]`` as an (count, 3) float32 array (tests/output only)."""
        n = int(self.count.numpy()[0])
        return self.samples.numpy()[:n].copy()
