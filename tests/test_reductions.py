"""Slotted whole-array reductions (solver/reductions.py) against numpy, at any thread and slot count."""

import numpy as np
import pytest
import warp as wp
from devices import DEVICE

from turbsph.solver.reductions import Reducer, compression_partials, fold_partials, length_partials, reduction_threads

wp.init()

RHO0 = 1000.0


def _densities(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return (RHO0 * (1.0 + 0.02 * rng.standard_normal(n))).astype(np.float32)


@pytest.mark.parametrize("n,threads,slots", [(1, 1, 1), (1000, 1, 1), (1000, 7, 3), (1000, 1000, 256), (4097, 300, 256)])
def test_compression_stats_any_thread_and_slot_count(n, threads, slots):
    """Sum and peak of max(rho - rho0, 0) / rho0 whatever the split into strided slices and slots; the slots end zeroed."""
    rho = _densities(n, seed=n + threads)
    rel = np.maximum(rho.astype(np.float64) - RHO0, 0.0) / RHO0
    partials = wp.zeros(2 * slots, dtype=float, device=DEVICE)
    stats = wp.array(np.array([0.25, 0.0], np.float32), device=DEVICE)  # the sum adds to what is there
    wp.launch(compression_partials, dim=threads, inputs=[wp.array(rho, device=DEVICE), n, RHO0, threads, slots, partials], device=DEVICE)
    wp.launch(fold_partials, dim=slots, inputs=[partials, slots, stats, 0, stats, 1], device=DEVICE)
    got = stats.numpy()
    assert got[0] == pytest.approx(0.25 + rel.sum(), rel=1e-5)
    assert got[1] == pytest.approx(rel.max(), rel=1e-6, abs=1e-12)
    assert not partials.numpy().any()


def test_reducer_reads_only_the_first_n():
    rho = _densities(100, seed=3)
    rho[50:] = 2.0 * RHO0  # past n: must not count
    stats = wp.zeros(2, dtype=float, device=DEVICE)
    Reducer(DEVICE).compression_stats(wp.array(rho, device=DEVICE), 50, RHO0, stats)
    rel = np.maximum(rho[:50].astype(np.float64) - RHO0, 0.0) / RHO0
    assert stats.numpy()[0] == pytest.approx(rel.sum(), rel=1e-5, abs=1e-9)
    assert stats.numpy()[1] == pytest.approx(rel.max(), rel=1e-6, abs=1e-12)


def test_cpu_reduction_is_the_sequential_sum():
    """On the CPU one thread and one slot sum in index order: bitwise the float32 running sum of per-particle atomics."""
    if DEVICE != "cpu":
        pytest.skip("CPU summation order")
    rho = _densities(5000, seed=11)
    stats = wp.zeros(2, dtype=float, device="cpu")
    assert reduction_threads(5000, "cpu") == 1
    Reducer("cpu").compression_stats(wp.array(rho, device="cpu"), 5000, RHO0, stats)
    running = np.float32(0.0)
    for r in rho:
        running = np.float32(running + np.float32(max(r - np.float32(RHO0), np.float32(0.0)) / np.float32(RHO0)))
    assert stats.numpy()[0] == running


@pytest.mark.parametrize("threads,slots", [(1, 1), (5, 2), (333, 256)])
def test_max_length_skips_non_finite(threads, slots):
    rng = np.random.default_rng(threads)
    v = rng.standard_normal((333, 3)).astype(np.float32)
    v[10] = [np.nan, 0.0, 0.0]
    v[20] = [np.inf, 1.0, 0.0]
    v[300] = [30.0, 40.0, 0.0]  # |v| = 50, the largest finite one
    partials = wp.zeros(2 * slots, dtype=float, device=DEVICE)
    out = wp.zeros(1, dtype=float, device=DEVICE)
    wp.launch(length_partials, dim=threads, inputs=[wp.array(v, dtype=wp.vec3, device=DEVICE), 333, threads, slots, partials], device=DEVICE)
    wp.launch(fold_partials, dim=slots, inputs=[partials, slots, out, -1, out, 0], device=DEVICE)
    assert out.numpy()[0] == pytest.approx(50.0, rel=1e-6)
    reducer = Reducer(DEVICE)
    reducer.max_length(wp.array(v[:300], dtype=wp.vec3, device=DEVICE), 300, out)  # keeps the larger earlier value
    assert out.numpy()[0] == pytest.approx(50.0, rel=1e-6)
    fresh = wp.zeros(1, dtype=float, device=DEVICE)
    reducer.max_length(wp.array(v[:300], dtype=wp.vec3, device=DEVICE), 300, fresh)
    finite = np.linalg.norm(v[:300], axis=1)
    assert fresh.numpy()[0] == pytest.approx(finite[np.isfinite(finite)].max(), rel=1e-6)


def test_reduction_threads():
    assert reduction_threads(0, "cpu") == 0
    assert reduction_threads(10**6, "cpu") == 1
