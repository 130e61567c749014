"""Whole-array reductions (sums and maxima over particles) without one atomic per particle.

A kernel in which every particle does ``wp.atomic_add(stats, 0, value)`` serialises a
million updates on one address: on an H100 that cost ~1 ms per PCISPH iteration at
1M particles (docs/performance.md, Finding 8). Here each of ``threads`` threads walks a
strided slice of the array (coalesced: thread t reads t, t + threads, ...), keeps its
partial sum and maximum in registers, and makes one atomic update at the end.

On the CPU, Warp runs a launch on one thread in index order, so a single reducing thread
gives exactly the old per-particle atomic order (bitwise the same sums).
"""

from __future__ import annotations

import warp as wp

CUDA_REDUCTION_THREADS = 4096  # ~31 per SM on an H100: enough to stream the array, few enough to keep atomics cheap


def reduction_threads(n: int, device) -> int:
    """Threads for a reduction over n values on ``device`` (1 on the CPU: the old summation order)."""
    if n <= 0:
        return 0
    if not wp.get_device(device).is_cuda:
        return 1
    return min(n, CUDA_REDUCTION_THREADS)


@wp.kernel
def compression_stats(
    rho: wp.array(dtype=float),
    n: int,
    rest_density: float,
    threads: int,
    stats: wp.array(dtype=float),
):
    """stats[0] += sum_i max(rho_i - rho0, 0) / rho0; stats[1] = max(stats[1], max_i of the same).

    PCISPH's convergence measure (solver/pressure/pcisph.py); ``stats`` is zeroed by the caller.
    """
    t = wp.tid()
    total = float(0.0)
    peak = float(0.0)
    i = t
    while i < n:
        rel = wp.max(rho[i] - rest_density, 0.0) / rest_density
        total += rel
        peak = wp.max(peak, rel)
        i += threads
    wp.atomic_add(stats, 0, total)
    wp.atomic_max(stats, 1, peak)


@wp.kernel
def max_finite_length(
    v: wp.array(dtype=wp.vec3),
    n: int,
    threads: int,
    out: wp.array(dtype=float),
):
    """out[0] = max(out[0], max_i |v_i|) over the finite |v_i| (the CFL speed and force scales)."""
    t = wp.tid()
    peak = float(0.0)
    i = t
    while i < n:
        s = wp.length(v[i])
        if wp.isfinite(s):
            peak = wp.max(peak, s)
        i += threads
    wp.atomic_max(out, 0, peak)


def launch_compression_stats(rho: wp.array, n: int, rest_density: float, stats: wp.array, device) -> None:
    """Adds PCISPH's [sum, max] relative compression of rho[:n] into ``stats`` (see :func:`compression_stats`)."""
    threads = reduction_threads(n, device)
    if threads:
        wp.launch(compression_stats, dim=threads, inputs=[rho, n, float(rest_density), threads, stats], device=device)


def launch_max_length(v: wp.array, n: int, out: wp.array, device) -> None:
    """out[0] = max(out[0], max |v[:n]|) over finite lengths (see :func:`max_finite_length`)."""
    threads = reduction_threads(n, device)
    if threads:
        wp.launch(max_finite_length, dim=threads, inputs=[v, n, threads, out], device=device)
