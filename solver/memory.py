"""Device memory of a run, as the sum of what each component says it allocates, and the pre-check."""

from __future__ import annotations

from .boundary import Boundary
from .cell_grid import estimated_grid_bytes
from .emitter import ParticleSources
from .health import SimulationError
from .model import WALL_LAYERS
from .pressure import solver_class
from .reorder import ParticleReorder
from .state import State
from .turbulence.method import TurbulenceMethod

SLACK_BYTES = 64 * 2**20  # the instant kernels' hash grid, Warp's own buffers


def per_particle_bytes(scene, model, cpu: bool = False) -> int:
    """Device bytes per particle slot, summed over the components that allocate per-slot arrays
    (cell grids, boundary and instant kernels are counted separately by :func:`estimated_bytes`); ``cpu``: of a run on
    the CPU (PCISPH keeps its per-slot gradients there)."""
    per = State.BYTES_PER_PARTICLE
    per += 2 * (4 + model.neighbor_capacity * 4)  # fluid-fluid and fluid-boundary neighbour lists
    per += solver_class(scene.solver.method).bytes_per_particle(scene, cpu)
    per += 12 if scene.solver.particle_shifting > 0 else 0
    per += TurbulenceMethod.bytes_per_particle(scene.turbulence)
    per += ParticleSources.bytes_per_particle(scene)
    if scene.solver.sort_every > 0 or ParticleSources.bytes_per_particle(scene):
        per += ParticleReorder.BYTES_PER_PARTICLE
    return per


def estimated_bytes(scene, model, capacity: int, boundary_count: int, cpu: bool = False) -> int:
    """Bytes a run of ``scene`` allocates for ``capacity`` particle slots and ``boundary_count`` boundary particles (on the
    CPU where ``cpu``)."""
    per = per_particle_bytes(scene, model, cpu)
    cells = scene.solver.grid_cells_per_support
    grids = estimated_grid_bytes(scene.domain.lo, scene.domain.hi, model.support, capacity, cells)  # fluid
    pad = (0.5 + WALL_LAYERS) * model.spacing  # the wall layers lie outside the domain
    grids += estimated_grid_bytes([v - pad for v in scene.domain.lo], [v + pad for v in scene.domain.hi], model.support, boundary_count, cells)
    return capacity * per + Boundary.bytes_for(boundary_count, model) + Boundary.bytes_for_extrapolation(boundary_count, model, scene) + grids + SLACK_BYTES


def free_bytes(device):
    """Free memory of ``device`` (GPU memory on CUDA, MemAvailable on the host), or None when unknown."""
    if device.is_cuda:
        return getattr(device, "free_memory", None)
    try:
        with open("/proc/meminfo") as fh:
            info = dict(line.split(":", 1) for line in fh)
        return int(info["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        return None


def check_memory(device, scene, model, capacity: int, boundary_count: int) -> None:
    """Refuse, before any allocation, a scene that cannot fit the device's free memory (one line)."""
    need = estimated_bytes(scene, model, capacity, boundary_count, cpu=not device.is_cuda)
    free = free_bytes(device)
    if free is not None and need > 0.9 * free:
        raise SimulationError(
            f"the scene needs about {need / 2**30:.1f} GiB of {'GPU' if device.is_cuda else 'host'} memory for {capacity:,} particle slots "
            f"and {boundary_count:,} boundary particles, but {free / 2**30:.1f} GiB are free on {device}; use a larger particles.spacing"
        )
