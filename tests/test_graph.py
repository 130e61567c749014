"""The graph path (a frame as one captured graph with device-side step and PCISPH loops) against the host loop.

Warp replays captured graphs on the CPU too, so CI checks here that the path CUDA runs by default
computes exactly what the host loop computes (same kernels, same order: bitwise equal on the CPU).
On CUDA (TURBSPH_TEST_DEVICE=cuda) float atomics sum in any order, so equality there is to a tolerance.
"""

import numpy as np
import pytest
import warp as wp

from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation, SimulationError
from devices import DEVICE
from paths import SCENES

EXACT = DEVICE == "cpu"

METHOD = ["turbulence.hermite=true", "turbulence.large.k=1", "turbulence.normal.k=1", "turbulence.small.k=0.05"]


def _run(overrides, graph, frames=4):
    sim = Simulation(load_scene(SCENES / "quick.toml", overrides), device=DEVICE, graph=graph)
    for _ in range(frames):
        sim.advance_frame()
    return sim, sim.reset_stats(), sim.frame()


@pytest.mark.parametrize("overrides, frames", [([], 4), (METHOD, 4), (["solver.method=wcsph"], 2)], ids=["pcisph", "pcisph+method", "wcsph"])
def test_graph_frames_equal_host_loop_frames(overrides, frames):
    """Two frames of WCSPH are about 240 steps (its step is a tenth of PCISPH's)."""
    host_sim, host_stats, host = _run(overrides, graph=False, frames=frames)
    graph_sim, graph_stats, graph = _run(overrides, graph=True, frames=frames)
    assert graph_sim.use_graph and not host_sim.use_graph
    assert graph_sim.time == host_sim.time
    if EXACT:
        assert graph_stats.steps == host_stats.steps > 0
        assert graph_stats.pressure_iterations == host_stats.pressure_iterations
        assert np.array_equal(graph.positions, host.positions)
        assert np.array_equal(graph.point_data["velocity"], host.point_data["velocity"])
        for key in host.point_data:
            if key.startswith("vorticity"):
                assert np.array_equal(graph.point_data[key], host.point_data[key]), key
    else:
        assert abs(graph_stats.steps - host_stats.steps) <= 2 and graph_stats.steps > 0
        assert np.abs(graph.positions - host.positions).max() < 2e-3  # m, after 0.16 s of a collapsing column


def test_slot_major_lists_give_the_particle_major_frames():
    """The neighbour-list layout is speed only: same neighbours in the same order, so the same frames."""
    frames = []
    for layout in ("particle-major", "slot-major"):
        sim = Simulation(load_scene(SCENES / "quick.toml", METHOD), device=DEVICE, neighbor_layout=layout)
        assert sim.fluid_nb.layout == sim.boundary.search.layout == layout
        for _ in range(2):
            sim.advance_frame()
        frames.append(sim.frame())
    if EXACT:
        assert np.array_equal(frames[0].positions, frames[1].positions)
        for key in frames[0].point_data:
            assert np.array_equal(frames[0].point_data[key], frames[1].point_data[key]), key
    else:
        assert np.abs(frames[0].positions - frames[1].positions).max() < 1e-3


def test_graph_run_steps_equal_host_steps():
    sims = []
    for graph in (False, True):
        sim = Simulation(load_scene(SCENES / "quick.toml", METHOD), device=DEVICE, graph=graph)
        sim.state.frame_end.assign(np.array([1.0e30]))
        sim.run_steps(5)  # loads the kernels (host loop)
        sim.run_steps(7)  # captured once, replayed
        sims.append(sim)
    assert sims[0].stats.steps == sims[1].stats.steps == 12
    if EXACT:
        assert np.array_equal(sims[0].state.x.numpy(), sims[1].state.x.numpy())
    else:
        assert np.abs(sims[0].state.x.numpy() - sims[1].state.x.numpy()).max() < 1e-4


def test_emitters_keep_the_host_loop():
    sim = Simulation(load_scene(SCENES / "stream.toml", ["particles.spacing=0.04"]), device=DEVICE, graph=True)
    assert not sim.use_graph and "emitters" in sim.graph_reason


def test_graph_path_stops_on_the_detector_instead_of_looping():
    """PCISPH with Akinci's wall term at CFL 1 on the quick dam break at 3 cm (tests/test_stability.py's unstable
    setting): particles leave through a wall at step 73, in frame 3. The first frame runs on the host loop, the rest on
    graphs; the detector's flag must end the captured loop at that step (on a frame graph: before the frame's end time)
    and the host raise its message. Broken on purpose: the flags check removed from ``frame_loop_continue`` (the frame
    graph stepped on through the blow-up: still running after 300 s)."""
    from turbsph.pipelines.bench.stability import TURBULENCE_OFF

    probe = ["solver.method=pcisph", "solver.max_dt=1.0", "solver.cfl=1.0", "particles.spacing=0.03", 'boundary.pressure="akinci"', *TURBULENCE_OFF]
    sim = Simulation(load_scene(SCENES / "quick.toml", probe), device=DEVICE, graph=True)
    with pytest.raises(SimulationError, match="left the domain through a wall"):
        for _ in range(40):
            sim.advance_frame()
    assert sim.frame_index >= 1  # the host-loop first frame passed; a graph frame raised
    if sim.graph_level == sim.GRAPH_FRAME:
        assert sim.time < (sim.frame_index + 1) * sim.scene.output.frame_dt - 1e-6, sim.time
    wp.synchronize_device(sim.device)


def test_a_failing_capture_falls_back_to_the_host_loop(monkeypatch):
    """A device or driver that cannot capture (e.g. no conditional graph nodes) warns once and runs on."""
    sim = Simulation(load_scene(SCENES / "quick.toml"), device=DEVICE, graph=True)
    sim.advance_frame()

    def refuse(*args, **kwargs):
        raise RuntimeError("conditional nodes not supported")

    monkeypatch.setattr(wp, "capture_while", refuse)
    with pytest.warns(RuntimeWarning, match="graph capture failed"):
        sim.advance_frame()
    assert not sim.use_graph and "conditional nodes" in sim.graph_reason
    sim.advance_frame()
    assert sim.frame_index == 3 and sim.time == pytest.approx(3 * sim.scene.output.frame_dt)


def test_a_graph_that_cannot_be_instantiated_falls_back_one_level(monkeypatch):
    """CUDA instantiates a graph at its first launch; if the top level's graph cannot be (seen on an H100: memory
    allocation nodes of the hash-grid build inside the step loop's conditional body), the run goes on one level
    down (CPU: frame -> step graphs; CUDA, whose top is the step level: the host loop), and computes the same frames."""
    _, host_stats, host = _run(METHOD, graph=False)
    sim = Simulation(load_scene(SCENES / "quick.toml", METHOD), device=DEVICE, graph=True)
    real = wp.capture_launch
    refused = []

    def first_frame_graph_refused(graph, *args, **kwargs):
        if not refused:
            refused.append(graph)
            raise RuntimeError("Graph creation error: Warp CUDA error 1: invalid argument")
        return real(graph, *args, **kwargs)

    monkeypatch.setattr(wp, "capture_launch", first_frame_graph_refused)
    top = sim.graph_level
    with pytest.warns(RuntimeWarning, match="graph launch failed"):
        for _ in range(4):
            sim.advance_frame()
    if sim.device.is_cuda:
        assert top == sim.GRAPH_STEP and sim.graph_level == sim.GRAPH_NONE and not sim.use_graph
    else:
        assert top == sim.GRAPH_FRAME and sim.graph_level == sim.GRAPH_STEP and sim.use_graph
    stats, frame = sim.reset_stats(), sim.frame()
    assert abs(stats.steps - host_stats.steps) <= (0 if EXACT else 2)
    if EXACT:
        assert stats.pressure_iterations == host_stats.pressure_iterations
        assert np.array_equal(frame.positions, host.positions)


def test_step_level_graphs_equal_host_loop_frames():
    """The CUDA default: one captured graph per step (PCISPH iterating on the device)."""
    _, host_stats, host = _run(METHOD, graph=False)
    sim, stats, frame = _run(METHOD, graph="step")
    assert sim.graph_level == sim.GRAPH_STEP and abs(stats.steps - host_stats.steps) <= (0 if EXACT else 2)
    if EXACT:
        assert stats.pressure_iterations == host_stats.pressure_iterations
        assert np.array_equal(frame.positions, host.positions)
        assert np.array_equal(frame.point_data["vorticity_small"], host.point_data["vorticity_small"])


def test_step_graphs_never_capture_the_hash_grid_build():
    """On an H100 a hash-grid build (radix sort) inside a captured graph lost its sort buffer and the run
    went NaN; the step level must build the grid eagerly, outside every capture."""
    sim = Simulation(load_scene(SCENES / "quick.toml", METHOD), device=DEVICE, graph="step")
    builds, real = [], sim.fluid_nb.build_grid

    def build_grid(x):
        builds.append(sim.device.is_capturing)
        real(x)

    sim.fluid_nb.build_grid = build_grid
    for _ in range(3):
        sim.advance_frame()
    assert sim.graph_level == sim.GRAPH_STEP
    assert builds and not any(builds)


def test_default_loop_is_step_graphs_on_cuda_and_the_host_loop_on_the_cpu():
    sim = Simulation(load_scene(SCENES / "quick.toml"), device=DEVICE)
    if sim.device.is_cuda:
        assert sim.use_graph and sim.graph_level == sim.GRAPH_STEP
    else:
        assert not sim.use_graph
