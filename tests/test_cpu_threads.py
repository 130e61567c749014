"""Range launches on the CPU (solver/passes.py): threaded launches give bitwise the serial results.

Warp's CPU backend runs one launch on one thread; the Launcher splits a launch of a ``range_safe`` kernel
into contiguous index ranges launched from a thread pool. These tests check (1) that Warp itself runs
concurrent CPU launches of one kernel on disjoint ranges exactly as one serial launch (NVIDIA/warp#224:
a static thread-index variable once made that unsafe), (2) that the ranges cover every index exactly
once, (3) that whole simulations give bitwise the serial frames, on the host loop and on the graph path,
and that the neighbour lists' overflow flag folds to the serial value.

Broken on purpose to see these fail (then restored):
- an off-by-one in the range bounds, each range launched over ``bounds[r + 1] - bounds[r] - 1`` indices (the
  last index of every range skipped): 21 of 39 failed - every split case of test_every_index_runs_exactly_once,
  both frame tests, the graph test, the recorded dam break and the overflow fold (lists left stale).
- the twin's offset dropped (``i = wp.tid()`` kept, ``first`` ignored): 22 failed, the same plus the
  concurrent-launch test. (This first passed: Warp hashes a kernel's source text, and the twin was then
  built from the original text plus an AST transformer, so the cached build was reused. The twin is now
  built from its rewritten text, which the cache hashes.)
- every range writing the overflow flag itself (no per-range slot, no fold): the overflow test still
  passed (a race needs two ranges overflowing in the same instant); it guards the folded value only.

The suite runs with TURBSPH_CPU_THREADS=1 per xdist worker (tests/conftest.py); the tests here set the
thread count themselves.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
import warp as wp

from devices import DEVICE
from paths import SCENES
from turbsph.solver import passes
from turbsph.solver.passes import THREADS_ENV, Launcher, default_cpu_threads, range_safe, range_twin, split_bounds
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

pytestmark = pytest.mark.skipif(DEVICE != "cpu", reason="range launches are the CPU path (CUDA launches once)")

METHOD = ["turbulence.hermite=true", "turbulence.large.k=1", "turbulence.normal.k=1", "turbulence.small.k=0.05"]


@range_safe
@wp.kernel
def _churn(x: wp.array(dtype=wp.vec3), y: wp.array(dtype=wp.vec3), n: int, out: wp.array(dtype=float), hits: wp.array(dtype=wp.int32)):
    """Float work that depends on the index (scattered reads), and a visit count per index."""
    i = wp.tid()
    xi = x[i]
    acc = float(0.0)
    for k in range(24):
        j = (i * 7919 + k * 104729) % n
        d = xi - y[j]
        acc += wp.sin(wp.dot(d, d)) / (1.0 + float(k))
    out[i] = acc
    hits[i] = hits[i] + 1


def _arrays(n, seed=1):
    rng = np.random.default_rng(seed)
    x = wp.array(rng.random((n, 3), dtype=np.float32), dtype=wp.vec3, device="cpu")
    y = wp.array(rng.random((n, 3), dtype=np.float32), dtype=wp.vec3, device="cpu")
    return x, y, wp.zeros(n, dtype=float, device="cpu"), wp.zeros(n, dtype=wp.int32, device="cpu")


def test_warp_concurrent_launches_of_one_kernel_are_the_serial_results():
    """Two (and three) Python threads launching the same kernel on disjoint ranges, many times, at once."""
    n = 60_001
    x, y, out, hits = _arrays(n)
    wp.launch(_churn, n, inputs=[x, y, n, out, hits], device="cpu")
    want = out.numpy().view(np.uint32).copy()
    twin = range_twin(_churn)
    for parts in (2, 3):
        bounds = split_bounds(n, parts)
        for _ in range(15):
            out.zero_()
            hits.zero_()
            go = threading.Barrier(parts)

            def run(r):
                go.wait()  # start together
                wp.launch(twin, bounds[r + 1] - bounds[r], inputs=[x, y, n, out, hits, bounds[r]], device="cpu")

            threads = [threading.Thread(target=run, args=(r,)) for r in range(parts)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            assert np.array_equal(out.numpy().view(np.uint32), want)
            assert (hits.numpy() == 1).all()


@pytest.mark.parametrize("threads", [1, 2, 3, 4, 7])
@pytest.mark.parametrize("dim", [1, 255, 512, 513, 2048, 10_007])
def test_every_index_runs_exactly_once(threads, dim):
    x, y, out, hits = _arrays(dim, seed=dim)
    launch = Launcher("cpu", threads=threads, min_split_seconds=0.0)
    for _ in range(6):  # the first 4 launches of a twin run its ranges one after another (load, timing), then the pool
        launch(_churn, dim, [x, y, dim, out, hits])
    assert (hits.numpy() == 6).all(), np.flatnonzero(hits.numpy() != 6)[:5]
    ref = wp.zeros(dim, dtype=float, device="cpu")
    wp.launch(_churn, dim, inputs=[x, y, dim, ref, wp.zeros(dim, dtype=wp.int32, device="cpu")], device="cpu")
    assert np.array_equal(out.numpy().view(np.uint32), ref.numpy().view(np.uint32))
    assert launch.range_count(_churn, dim) == (1 if threads == 1 else max(1, min(4 * threads, dim // launch.min_per_range)))


def test_range_safe_refuses_what_it_cannot_split():
    def atomics(a: wp.array(dtype=float)):
        i = wp.tid()
        wp.atomic_add(a, 0, float(i))

    with pytest.raises(TypeError, match="atomics"):
        range_safe(wp.kernel(atomics, module="unique"))

    def two_d(a: wp.array2d(dtype=float)):
        i, j = wp.tid()
        a[i, j] = 1.0

    with pytest.raises(TypeError, match="one name"):
        range_safe(wp.kernel(two_d, module="unique"))

    def unassigned(a: wp.array(dtype=float)):
        a[wp.tid()] = 1.0

    with pytest.raises(TypeError, match="only as"):
        range_safe(wp.kernel(unassigned, module="unique"))


def test_kernels_not_marked_launch_whole():
    @wp.kernel
    def plain(a: wp.array(dtype=float)):
        i = wp.tid()
        a[i] = float(i)

    assert range_twin(plain) is None
    assert Launcher("cpu", threads=4).range_count(plain, 100_000) == 1
    assert Launcher("cpu", threads=4).range_count(_churn, 100_000) == 16  # passes.RANGES_PER_THREAD per thread
    x, y, out, hits = _arrays(4096)
    slow_only = Launcher("cpu", threads=2, min_split_seconds=10.0)  # nothing takes 10 s: measured, then whole
    for _ in range(1 + passes.TIMED_LAUNCHES):
        assert slow_only.range_count(_churn, 4096) == 8
        slow_only(_churn, 4096, [x, y, 4096, out, hits])
    assert slow_only.range_count(_churn, 4096) == 1


def test_thread_count_defaults_and_overrides(monkeypatch):
    monkeypatch.setenv(THREADS_ENV, "3")
    assert default_cpu_threads() == 3 and Launcher("cpu").threads == 3
    assert Launcher("cpu", threads=2).threads == 2
    monkeypatch.delenv(THREADS_ENV)
    assert Launcher("cpu").threads >= 1
    monkeypatch.setenv(THREADS_ENV, "0")
    with pytest.raises(ValueError, match=THREADS_ENV):
        Launcher("cpu")


def _frames(monkeypatch, threads, overrides, graph=False, frames=3, scene="quick.toml"):
    monkeypatch.setenv(THREADS_ENV, str(threads))
    monkeypatch.setattr(passes, "MIN_SPLIT_SECONDS", 0.0)  # split every range-safe launch, however short
    sim = Simulation(load_scene(SCENES / scene, overrides), device="cpu", graph=graph)
    assert sim.launch.threads == threads and sim.fluid_nb.launch.threads == threads
    out = [sim.frame()]
    for _ in range(frames):
        sim.advance_frame()
        out.append(sim.frame())
    return out


def _assert_same(a, b):
    for fa, fb in zip(a, b, strict=True):
        assert fa.step == fb.step
        assert np.array_equal(fa.positions, fb.positions), f"frame {fa.index}: positions differ"
        for name in fa.point_data:
            assert np.array_equal(fa.point_data[name], fb.point_data[name]), f"frame {fa.index}: {name} differs"


@pytest.mark.parametrize("overrides, frames", [(METHOD, 3), (["solver.method=wcsph"], 2)], ids=["pcisph+method", "wcsph"])
def test_threaded_frames_are_bitwise_the_serial_frames(monkeypatch, overrides, frames):
    _assert_same(_frames(monkeypatch, 1, overrides, frames=frames), _frames(monkeypatch, 2, overrides, frames=frames))


def test_threaded_graph_frames_equal_threaded_host_loop_frames(monkeypatch):
    """A CPU graph records whole launches (nothing is split while capturing): its frames are the host loop's."""
    host = _frames(monkeypatch, 2, METHOD, graph=False)
    _assert_same(host, _frames(monkeypatch, 2, METHOD, graph=True))


def test_threaded_dam_break_is_the_recorded_frames(monkeypatch):
    """One case of tests/test_frames_bitwise.py (hashes recorded serially, before range launches) on 2 threads."""
    import json

    from test_frames_bitwise import RECORD, run_case

    monkeypatch.setenv(THREADS_ENV, "2")
    monkeypatch.setattr(passes, "MIN_SPLIT_SECONDS", 0.0)
    recorded = json.loads(RECORD.read_text())["dam_break_method"]
    assert run_case("dam_break_method") == recorded


def test_overflow_flag_folds_to_the_serial_value(monkeypatch):
    from turbsph.solver.neighbors import NeighborSearch

    rng = np.random.default_rng(3)
    x = wp.array(rng.random((4000, 3), dtype=np.float32), dtype=wp.vec3, device="cpu")
    params = Simulation(load_scene(SCENES / "quick.toml"), device="cpu").params  # not periodic
    got = []
    for threads in (1, 2, 3):
        search = NeighborSearch(capacity=4000, max_neighbors=8, radius=0.15, periodic=False, device="cpu", bounds=((0, 0, 0), (1, 1, 1)),
                                launch=Launcher("cpu", threads=threads, min_split_seconds=0.0))
        search.build_grid(x)
        for _ in range(6):  # the first 4 launches of the twin run its ranges one after another, then the pool
            search.query(x, x, 4000, params)
        got.append((int(search.overflow.numpy()[0]), search.lists.count.numpy().copy(), search.lists.index.numpy().copy()))
    assert got[0][0] > 8
    for g in got[1:]:
        assert g[0] == got[0][0] and np.array_equal(g[1], got[0][1]) and np.array_equal(g[2], got[0][2])
