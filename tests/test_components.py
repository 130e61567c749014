"""The components Simulation is wired from: the step's pass list, what each component allocates, the detector.

Known answers, not recorded output: the pass list of each solver is the paper's Figure 1 as
docs/architecture.md writes it; the memory pre-check's per-particle bytes equal the bytes of the
per-particle arrays the components really allocate; a particle pushed out of the domain is named.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from paths import SCENES
from turbsph.solver.advection import FLAG_BAD_PARTICLE, FLAG_OUTSIDE
from turbsph.solver.cell_grid import CellGrid
from turbsph.solver.memory import per_particle_bytes
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation, SimulationError
from turbsph.solver.turbulence.instant_kernels import InstantKernels

CONVENTIONAL = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0"]
METHOD = ["turbulence.hermite=true", "turbulence.large.k=1", "turbulence.normal.k=1", "turbulence.small.k=0.05"]
BASE = ["time step", "neighbors", "density", "velocity at t"]
CONTINUITY = ["time step", "neighbors", "velocity at t"]  # WCSPH's default: no summation pass, the density integrated before the drift


@pytest.mark.parametrize(
    "overrides, expected",
    [
        (["solver.method=pcisph", *CONVENTIONAL], BASE + ["non-pressure forces", "pressure (PCISPH)", "kick", "drift"]),
        (["solver.method=wcsph", *CONVENTIONAL], CONTINUITY + ["pressure (Tait)", "forces", "kick", "density (continuity)", "drift"]),
        (["solver.method=wcsph", "solver.wcsph.density=summation", *CONVENTIONAL], BASE + ["pressure (Tait)", "forces", "kick", "drift"]),
        (["solver.method=pcisph", *METHOD], BASE + ["non-pressure forces", "pressure (PCISPH)", "kick", "velocity at t (Hermite)",
                                                    "vorticity large (instant kernels)", "vorticity small: 2H filter (SSV)",
                                                    "neighbour walk: viscosity at t, SPH curl, div tau", "vorticity evolution (Eq. 12)",
                                                    "vorticity confinement (Eq. 6)", "external force", "drift"]),
        (["solver.method=wcsph", "turbulence.hermite=false", "turbulence.large.k=0", "turbulence.small.k=0", "turbulence.normal.k=1"],
         CONTINUITY + ["pressure (Tait)", "forces", "kick", "velocity at t (linear)", "neighbour walk: viscosity at t, SPH curl, div tau",
                       "vorticity evolution (Eq. 12)", "vorticity confinement (Eq. 6)", "external force", "density (continuity)", "drift"]),
    ],
    ids=["pcisph", "wcsph", "wcsph-summation", "pcisph+method", "wcsph+normal"],
)
def test_the_step_is_the_papers_figure_1_with_only_the_terms_the_scene_uses(overrides, expected):
    """Broken on purpose: the method's passes appended even when inactive (the conventional cases failed)."""
    sim = Simulation(load_scene(SCENES / "quick.toml", overrides), device="cpu")
    assert [name for name, _ in sim.passes] == expected
    if expected[-2] == "kick":  # nothing of the method exists: no f_ext, no scale arrays
        assert not hasattr(sim.turbulence, "accel_ext") and sim.turbulence.scales == {} and sim.turbulence.kernels is None


def _per_particle_arrays(root, capacity: int) -> int:
    """Bytes of every distinct Warp array of ``capacity`` rows reachable from ``root`` (cell grids and instant
    kernels excepted: the estimate counts those separately)."""
    seen, total = set(), 0
    stack = [root]
    while stack:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, (CellGrid, InstantKernels, type)):
            continue
        seen.add(id(obj))
        if isinstance(obj, wp.array):
            if obj.shape[0] == capacity or (obj.ndim == 2 and capacity in obj.shape):
                total += int(np.prod(obj.shape)) * wp.types.type_size_in_bytes(obj.dtype)
            continue
        if isinstance(obj, (list, tuple)):
            stack.extend(obj)
        elif isinstance(obj, dict):
            stack.extend(obj.values())
        elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("turbsph.solver"):
            stack.extend(vars(obj).values())
        elif hasattr(obj, "_cls") or type(obj).__name__ in ("NeighborList", "ScaleState"):  # Warp structs
            stack.extend(getattr(obj, name) for name in dir(obj) if not name.startswith("_") and not callable(getattr(obj, name)))
    return total


@pytest.mark.parametrize(
    "scene_file, overrides",
    [
        ("quick.toml", ["solver.method=pcisph", *CONVENTIONAL]),
        ("taylor_green_2d.toml", ["solver.method=wcsph"]),  # with its particle shifting (no free surface)
        ("quick.toml", ["solver.method=pcisph", *METHOD]),
        ("quick.toml", ["solver.method=dfsph", *CONVENTIONAL]),
        ("quick.toml", ["solver.method=dfsph", "solver.dfsph.chebyshev=0.9", *CONVENTIONAL]),
        ("stream.toml", ["particles.spacing=0.04"]),
    ],
    ids=["pcisph", "wcsph+shifting", "pcisph+method", "dfsph", "dfsph+chebyshev", "stream"],
)
def test_memory_estimate_is_the_sum_of_what_the_components_allocate(scene_file, overrides, monkeypatch):
    """The estimate is of the lists at their full capacity (as on CUDA; the CPU host loop's fitted lists take less and
    grow at most to it). Broken on purpose: PCISPH's scratch counted as 28 B instead of 40 (both PCISPH cases failed by
    12 B per slot)."""
    scene = load_scene(SCENES / scene_file, overrides)
    fitted = Simulation(scene, device="cpu")
    fitted.sort_particles()  # the reorder scratch exists
    monkeypatch.setattr(Simulation, "_fit_neighbor_lists", lambda self: None)
    sim = Simulation(scene, device="cpu")
    sim.sort_particles()
    actual = _per_particle_arrays(sim, sim.capacity)
    assert actual == per_particle_bytes(sim.scene, sim.model, cpu=True) * sim.capacity
    assert _per_particle_arrays(fitted, fitted.capacity) < actual


def test_a_particle_pushed_through_a_wall_is_named_with_where_and_when():
    """Broken on purpose: the message built from the flag's particle index without the id lookup (failed on the id)."""
    sim = Simulation(load_scene(SCENES / "quick.toml", CONVENTIONAL), device="cpu")
    sim.advance_frame()
    n = sim.particle_count
    x = sim.state.x.numpy()
    k = n // 2
    x[k] = np.asarray(sim.scene.domain.hi) + 1.0  # far outside the +x, +y, +z walls
    sim.state.x.assign(x)
    flags = sim.state.flags.numpy()
    flags[FLAG_OUTSIDE], flags[FLAG_BAD_PARTICLE] = 1, k
    sim.state.flags.assign(flags)
    with pytest.raises(SimulationError) as err:
        sim.health.check()
    message = str(err.value)
    pid = int(sim.state.ids.numpy()[k])
    assert "1 particles left the domain through a wall" in message
    assert f"particle {pid} at" in message and "step" in message and "try a smaller solver.cfl" in message


def test_every_point_field_of_a_frame_has_its_unit_in_the_field_data():
    """A ParaView user finds each field's unit in the file (field data ``point_field_units``).

    Broken on purpose: vorticity_small misspelt in the units text (failed on that name)."""
    sim = Simulation(load_scene(SCENES / "quick.toml", ["particles.spacing=0.04", *METHOD]), device="cpu")
    frame = sim.frame()
    units = frame.field_data["point_field_units"]
    for name in frame.point_data:
        base = name[: -len("_magnitude")] if name.endswith("_magnitude") else name
        assert base in units, name
    assert "vorticity_small [m/s^3]" in units and "[1/s]" in units
