"""Cell sorting of the particle arrays (solver/reorder.py) and asynchronous frame snapshots (solver/snapshot.py)."""

import numpy as np
import pytest

from turbsph.solver.frame import Frame, PendingFrame
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
from turbsph.vtk_io import FrameWriteError, FrameWriter
from turbsph.vtk_io.reader import grid_arrays, read_vtu
from devices import DEVICE
from paths import SCENES

METHOD = ["turbulence.hermite=true", "turbulence.large.k=1", "turbulence.normal.k=1", "turbulence.small.k=0.05"]


def _by_id(sim):
    """Carried per-particle state keyed by id: x, v_half, v_half_prev, accel_prev, rho, carried vorticity."""
    s, n = sim.state, sim.state.count
    order = np.argsort(s.ids.numpy()[:n])
    arrays = [s.x, s.v_half, s.v_half_prev, s.accel_prev, s.rho] + list(sim.turbulence.output_arrays().values())
    return s.ids.numpy()[:n][order], [a.numpy()[:n][order] for a in arrays]


def test_sorting_permutes_every_carried_array_and_groups_each_cell():
    sim = Simulation(load_scene(SCENES / "quick.toml", METHOD + ["solver.sort_every=0"]), device=DEVICE)
    for _ in range(3):
        sim.advance_frame()
    ids_before, before = _by_id(sim)
    sim.sort_particles()
    ids_after, after = _by_id(sim)
    assert np.array_equal(ids_before, ids_after)
    for a, b in zip(before, after):
        assert np.array_equal(a, b)  # a permutation: every value stays with its particle, bit for bit
    # particles that share a grid cell are one contiguous run, the cells in order (x fastest)
    grid = sim.fluid_nb.grid
    x = sim.state.x.numpy()[: sim.state.count]  # float32, the device's arithmetic
    lo = np.array(sim.scene.domain.lo, dtype=np.float32)
    cells = np.clip(np.floor((x - lo) * np.float32(1.0 / grid.cell)), 0, np.array(grid.dims) - 1).astype(np.int64)
    keys = (cells[:, 2] * grid.dims[1] + cells[:, 1]) * grid.dims[0] + cells[:, 0]
    assert grid.cell == pytest.approx(sim.model.support)  # cells of side H (solver/cell_grid.py)
    assert np.all(np.diff(keys) >= 0)
    assert np.count_nonzero(np.diff(keys)) + 1 == len(np.unique(keys)) > 10


def test_sorting_changes_the_order_not_the_flow():
    """Sorted every frame against never: the same flow to float rounding after 3 frames (0.12 s) of a collapsing column
    (measured 1.1e-6 m, 8.5e-5 m/s; the rounding grows chaotically at the wall impact that follows: 7.8e-3 m/s a frame later)."""
    frames = []
    for every in (0, 1):
        sim = Simulation(load_scene(SCENES / "quick.toml", METHOD + [f"solver.sort_every={every}"]), device=DEVICE)
        for _ in range(3):
            sim.advance_frame()
        f = sim.frame()
        order = np.argsort(f.point_data["id"])
        frames.append((f.positions[order], f.point_data["velocity"][order], sim.reorder.sorts if sim.reorder else 0))
    (x0, u0, sorts0), (x1, u1, sorts1) = frames
    assert sorts0 == 0 and sorts1 == 4  # frames 1-3, and frame 4's before the first half of its first step (the frame's point)
    assert np.abs(x1 - x0).max() < 1e-5  # m
    assert np.abs(u1 - u0).max() < 1e-3  # m/s (speeds ~2 m/s)


def test_a_snapshot_is_the_state_when_taken():
    sim = Simulation(load_scene(SCENES / "quick.toml", METHOD), device=DEVICE)
    sim.advance_frame()
    now = sim.frame()
    pending = sim.snapshot()
    assert (pending.index, pending.time, pending.particle_count) == (now.index, now.time, now.particle_count)
    sim.advance_frame()  # the solver steps on while the copies are in flight
    later = pending.result()
    assert pending.result() is later
    assert later.time == now.time and later.step == now.step
    assert np.array_equal(later.positions, now.positions)
    for key, values in now.point_data.items():
        assert np.array_equal(later.point_data[key], values), key
    assert {"vorticity_large", "vorticity_small_magnitude"} <= set(later.point_data)


def _frame(index, n=5):
    x = np.arange(3 * n, dtype=np.float32).reshape(n, 3)
    return Frame(index=index, time=0.1 * index, step=index, positions=x, point_data={"speed": np.ones(n, np.float32)})


def test_the_writer_assembles_pending_frames_and_reports_a_failed_one(tmp_path):
    def failing():
        raise ValueError("state not finite")

    resolved = []

    def after_the_failure():
        resolved.append(3)  # still resolved (a snapshot's staging slot is freed), never written
        return _frame(3)

    with pytest.raises(FrameWriteError, match="frame 2.*state not finite") as err:
        with FrameWriter(tmp_path) as writer:
            writer.write(_frame(0))
            writer.write(PendingFrame(1, 0.1, 1, 5, lambda: _frame(1)))
            writer.write(PendingFrame(2, 0.2, 2, 5, failing))
            writer._worker.jobs.join()
            writer._worker.jobs.put(PendingFrame(3, 0.3, 3, 5, after_the_failure))  # as if queued before the error showed
            writer.flush()
    assert isinstance(err.value.__cause__, ValueError) and resolved == [3]
    assert [e.file for e in writer.entries] == ["particles_000000.vtu", "particles_000001.vtu"]
    back = grid_arrays(read_vtu(tmp_path / "particles_000001.vtu"))
    assert np.array_equal(back["points"], _frame(1).positions)


def test_a_dropped_snapshot_gives_its_staging_back():
    import gc

    sim = Simulation(load_scene(SCENES / "quick.toml", ["output.frames=1"]), device=DEVICE)
    for _ in range(sim.snapshot_staging.slot_count + 2):
        sim.snapshot()  # never resolved: each is dropped at once (on CUDA it held a pinned slot)
        gc.collect()
    assert sim.frame().particle_count == sim.particle_count  # a further snapshot still finds a free slot


def test_a_non_finite_snapshot_is_described_from_its_own_copy():
    from turbsph.solver.simulation import SimulationError

    sim = Simulation(load_scene(SCENES / "quick.toml", ["output.frames=2"]), device=DEVICE)
    sim.advance_frame()
    x = sim.state.x.numpy()
    x[7] = np.nan
    sim.state.x.assign(x)
    bad_id = int(sim.state.ids.numpy()[7])
    pending = sim.snapshot()
    sim.state.x.assign(np.zeros_like(x))  # the live state changes after the snapshot; the message must not follow it
    with pytest.raises(SimulationError, match=rf"1 particles got non-finite .*particle {bad_id}\).* at step {pending.step}, t = {pending.time:.5g} s"):
        pending.result()
    with pytest.raises(SimulationError):  # the same error again, not a different one
        pending.result()
