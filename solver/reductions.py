"""Whole-array reductions (sums and maxima over particles) without one atomic per particle.

A kernel in which every particle does ``wp.atomic_add(stats, 0, value)`` serialises a
million updates on one address: on an H100 that cost ~1.2 ms per PCISPH iteration at
1M particles (docs/performance.md, "Reductions without same-address atomics"). Here a reduction is two launches:

1. ``threads`` threads (about n / 16) each walk a strided slice of the array (coalesced:
   thread t reads t, t + threads, ...), keep a partial sum and maximum in registers, and
   add them into one of ``SLOTS`` partial slots (slot t mod SLOTS), so each address sees
   ~n / (16 SLOTS) atomics and the slots are updated in parallel;
2. one thread per slot folds it into the result (SLOTS atomics) and zeroes it for the next use.

On the CPU, Warp runs a launch on one thread in index order, so one reducing thread and
one slot give exactly the old per-particle atomic order (bitwise the same sums).
"""

from __future__ import annotations

import warp as wp

CUDA_SLOTS = 256  # partial slots on CUDA
ITEMS_PER_THREAD = 16  # array elements per reducing thread on CUDA


def reduction_threads(n: int, device) -> int:
    """Threads for a reduction over n values on ``device`` (1 on the CPU: the old summation order)."""
    if n <= 0:
        return 0
    if not wp.get_device(device).is_cuda:
        return 1
    return min(n, max(CUDA_SLOTS, -(-n // ITEMS_PER_THREAD)))


def reduction_slots(device) -> int:
    return CUDA_SLOTS if wp.get_device(device).is_cuda else 1


@wp.kernel
def compression_partials(
    rho: wp.array(dtype=float),
    n: int,
    rest_density: float,
    threads: int,
    slots: int,
    partials: wp.array(dtype=float),
):
    """Partial [sum, max] of max(rho_i - rho0, 0) / rho0 into slot (t mod slots): sums at [s], maxima at [slots + s]."""
    t = wp.tid()
    total = float(0.0)
    peak = float(0.0)
    i = t
    while i < n:
        rel = wp.max(rho[i] - rest_density, 0.0) / rest_density
        total += rel
        peak = wp.max(peak, rel)
        i += threads
    s = t % slots
    wp.atomic_add(partials, s, total)
    wp.atomic_max(partials, slots + s, peak)


@wp.kernel
def length_partials(
    v: wp.array(dtype=wp.vec3),
    n: int,
    threads: int,
    slots: int,
    partials: wp.array(dtype=float),
):
    """Partial max over the finite |v_i| into slot (t mod slots) (at [slots + s]; the sums [s] stay 0)."""
    t = wp.tid()
    peak = float(0.0)
    i = t
    while i < n:
        s = wp.length(v[i])
        if wp.isfinite(s):
            peak = wp.max(peak, s)
        i += threads
    wp.atomic_max(partials, slots + t % slots, peak)


@wp.kernel
def fold_partials(partials: wp.array(dtype=float), slots: int, sum_out: wp.array(dtype=float), sum_index: int,
                  max_out: wp.array(dtype=float), max_index: int):
    """One thread per slot: sum_out[sum_index] += its sum, max_out[max_index] = max(it, its max); the slot <- 0.

    A negative index skips that output. (One thread looping over the slots was latency-bound: ~0.2 ms per
    reduction at 24k on the H100.)
    """
    s = wp.tid()
    total = partials[s]
    peak = partials[slots + s]
    partials[s] = 0.0
    partials[slots + s] = 0.0
    if sum_index >= 0:
        wp.atomic_add(sum_out, sum_index, total)
    if max_index >= 0:
        wp.atomic_max(max_out, max_index, peak)


class Reducer:
    """Partial slots for reductions on one device (reused by every reduction of a simulation)."""

    def __init__(self, device):
        self.device = device
        self.slots = reduction_slots(device)
        self.partials = wp.zeros(2 * self.slots, dtype=float, device=device)

    def compression_stats(self, rho: wp.array, n: int, rest_density: float, stats: wp.array) -> None:
        """stats[0] += sum_i max(rho_i - rho0, 0) / rho0 over rho[:n]; stats[1] = max(stats[1], the same's max).

        PCISPH's convergence measure (solver/pressure/pcisph.py); the caller zeroes ``stats``.
        """
        threads = reduction_threads(n, self.device)
        if threads:
            wp.launch(compression_partials, dim=threads, inputs=[rho, n, float(rest_density), threads, self.slots, self.partials], device=self.device)
            wp.launch(fold_partials, dim=self.slots, inputs=[self.partials, self.slots, stats, 0, stats, 1], device=self.device)

    def max_length(self, v: wp.array, n: int, out: wp.array) -> None:
        """out[0] = max(out[0], max |v[:n]|) over finite lengths (the CFL speed and force scales).

        Non-finite entries are skipped (the old in-kernel maxima recorded an infinite |a| too, which then
        stopped the run as a collapsed time step; now the drift's non-finite flag stops it, one step later).
        """
        threads = reduction_threads(n, self.device)
        if threads:
            wp.launch(length_partials, dim=threads, inputs=[v, n, threads, self.slots, self.partials], device=self.device)
            wp.launch(fold_partials, dim=self.slots, inputs=[self.partials, self.slots, out, -1, out, 0], device=self.device)
