"""Strided whole-array reductions (solver/reductions.py) against numpy, at any thread count."""

import numpy as np
import pytest
import warp as wp
from devices import DEVICE

from solver.reductions import compression_stats, launch_compression_stats, launch_max_length, max_finite_length, reduction_threads

wp.init()

RHO0 = 1000.0


def _densities(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (RHO0 * (1.0 + 0.02 * rng.standard_normal(n))).astype(np.float32)


@pytest.mark.parametrize("n,threads", [(1, 1), (1000, 1), (1000, 7), (1000, 1000), (4097, 64)])
def test_compression_stats_any_thread_count(n, threads):
    """Sum and peak of max(rho - rho0, 0) / rho0 whatever the split into strided slices (each index visited once)."""
    rho = _densities(n, seed=n + threads)
    rel = np.maximum(rho.astype(np.float64) - RHO0, 0.0) / RHO0
    stats = wp.zeros(2, dtype=float, device=DEVICE)
    wp.launch(compression_stats, dim=threads, inputs=[wp.array(rho, device=DEVICE), n, RHO0, threads, stats], device=DEVICE)
    got = stats.numpy()
    assert got[0] == pytest.approx(rel.sum(), rel=1e-5, abs=1e-9)
    assert got[1] == pytest.approx(rel.max(), rel=1e-6, abs=1e-12)


def test_compression_stats_reads_only_the_first_n():
    rho = _densities(100, seed=3)
    rho[50:] = 2.0 * RHO0  # past n: must not count
    stats = wp.zeros(2, dtype=float, device=DEVICE)
    launch_compression_stats(wp.array(rho, device=DEVICE), 50, RHO0, stats, DEVICE)
    rel = np.maximum(rho[:50].astype(np.float64) - RHO0, 0.0) / RHO0
    assert stats.numpy()[0] == pytest.approx(rel.sum(), rel=1e-5, abs=1e-9)
    assert stats.numpy()[1] == pytest.approx(rel.max(), rel=1e-6, abs=1e-12)


def test_cpu_reduction_is_the_sequential_sum():
    """On the CPU one thread sums in index order: bitwise the float32 running sum of the old per-particle atomics."""
    if DEVICE != "cpu":
        pytest.skip("CPU summation order")
    rho = _densities(5000, seed=11)
    stats = wp.zeros(2, dtype=float, device="cpu")
    assert reduction_threads(5000, "cpu") == 1
    launch_compression_stats(wp.array(rho, device="cpu"), 5000, RHO0, stats, "cpu")
    running = np.float32(0.0)
    for r in rho:
        running = np.float32(running + np.float32(max(r - np.float32(RHO0), np.float32(0.0)) / np.float32(RHO0)))
    assert stats.numpy()[0] == running


@pytest.mark.parametrize("threads", [1, 5, 333])
def test_max_finite_length_skips_non_finite(threads):
    rng = np.random.default_rng(threads)
    v = rng.standard_normal((333, 3)).astype(np.float32)
    v[10] = [np.nan, 0.0, 0.0]
    v[20] = [np.inf, 1.0, 0.0]
    v[300] = [30.0, 40.0, 0.0]  # |v| = 50, the largest finite one
    out = wp.zeros(1, dtype=float, device=DEVICE)
    wp.launch(max_finite_length, dim=threads, inputs=[wp.array(v, dtype=wp.vec3, device=DEVICE), 333, threads, out], device=DEVICE)
    assert out.numpy()[0] == pytest.approx(50.0, rel=1e-6)
    launch_max_length(wp.array(v[:300], dtype=wp.vec3, device=DEVICE), 300, out, DEVICE)  # keeps the larger earlier value
    assert out.numpy()[0] == pytest.approx(50.0, rel=1e-6)
    fresh = wp.zeros(1, dtype=float, device=DEVICE)
    launch_max_length(wp.array(v[:300], dtype=wp.vec3, device=DEVICE), 300, fresh, DEVICE)
    finite = np.linalg.norm(v[:300], axis=1)
    assert fresh.numpy()[0] == pytest.approx(finite[np.isfinite(finite)].max(), rel=1e-6)


def test_reduction_threads():
    assert reduction_threads(0, "cpu") == 0
    assert reduction_threads(10**6, "cpu") == 1
