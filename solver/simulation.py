"""A simulation built from a scene: the list of passes of one step, and frames out.

``Simulation(scene).step()`` runs one time step as the paper's Figure 1 (see
``docs/architecture.md``); ``advance_frame()`` steps to the next output time;
``frame()`` hands the current state out as a host :class:`~solver.frame.Frame`.
The step is assembled once from the scene (a list of named passes): a term
the scene does not use is not in the list, so it costs no launch and no memory.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Callable, Optional, Union

import numpy as np
import warp as wp

from . import geometry
from .advection import (
    FLAG_BAD_PARTICLE,
    FLAG_DT_COLLAPSE,
    FLAG_NONFINITE,
    FLAG_OUTSIDE,
    StepControl,
    choose_time_step,
    drift,
    extrapolate_velocity,
    frame_loop_continue,
    frame_loop_start,
    kick,
    apply_shift,
    particle_shift,
)
from .cell_grid import estimated_grid_bytes
from .density import compute_boundary_psi, compute_density
from .forces import TERM_GRAVITY, TERM_PRESSURE, TERM_VISCOSITY, compute_accelerations, pressure_accelerations
from .frame import Frame, PendingFrame
from .model import WALL_LAYERS, Model, expected_max_speed
from .neighbors import BOUNDARY_SELF_NEIGHBORS_AT_2D, NeighborSearch, list_capacity
from .reductions import Reducer
from .pressure.pcisph import add_arrays, correct_pressure, pcisph_loop_continue, pcisph_loop_start, predict_positions
from .pressure.wcsph import tait_params, tait_pressure
from .scene import Scene
from .emitter import ParticleSources, required_capacity
from .reorder import ParticleReorder
from .snapshot import SnapshotStaging, vector_magnitude
from .state import State



def estimated_bytes(capacity: int, boundary: int, scene: Scene) -> int:
    """Device memory a run allocates: state, two neighbour lists, solver scratch, turbulence arrays, boundary."""
    sf = scene.particles.support_factor
    per = 9 * 12 + 3 * 4  # State: 7 vec3 + rho, pressure, ids (+ scalars)
    per += 2 * (4 + list_capacity(sf) * 4)  # fluid-fluid and fluid-boundary neighbour lists
    per += 40 if scene.solver.method == "pcisph" else 0  # x*, rho*, a_np, a_p
    per += 12 if scene.solver.particle_shifting > 0 else 0
    t = scene.turbulence
    if t.hermite or t.any_vorticity:
        per += 12
        for name in ("large", "normal", "small"):
            if t.epsilon > 0 and getattr(t, name).k > 0:
                per += 36 + (12 + 12 + 36 + 12 if name == "small" else 0) + (12 if name == "large" else 0)
    if scene.domain.open_faces or scene.domain.open_top:
        per += 2 * 4  # keep mask and slots of the outflow compaction
    if scene.solver.sort_every > 0 or scene.domain.open_faces or scene.domain.open_top:
        per += ParticleReorder.BYTES_PER_PARTICLE
    support = sf * scene.particles.spacing
    cells = scene.solver.grid_cells_per_support
    grids = estimated_grid_bytes(scene.domain.lo, scene.domain.hi, support, capacity, cells)  # fluid
    pad = (0.5 + WALL_LAYERS) * scene.particles.spacing  # the wall layers lie outside the domain
    grids += estimated_grid_bytes([v - pad for v in scene.domain.lo], [v + pad for v in scene.domain.hi], support, boundary, cells)  # boundary
    boundary_bytes = boundary * (12 + 4 + 4 + list_capacity(sf, BOUNDARY_SELF_NEIGHBORS_AT_2D) * 4)
    return capacity * per + boundary_bytes + grids + 64 * 2**20  # + the instant kernels' hash grid, slack


def _check_memory(device, capacity: int, boundary: int, scene: Scene) -> None:
    """Refuse, before any allocation, a scene that cannot fit the device's free memory."""
    need = estimated_bytes(capacity, boundary, scene)
    free = None
    if device.is_cuda:
        free = getattr(device, "free_memory", None)
    else:
        try:
            with open("/proc/meminfo") as fh:
                info = dict(line.split(":", 1) for line in fh)
            free = int(info["MemAvailable"].split()[0]) * 1024
        except (OSError, KeyError, ValueError):
            free = None
    if free is not None and need > 0.9 * free:
        raise SimulationError(
            f"the scene needs about {need / 2**30:.1f} GiB of {'GPU' if device.is_cuda else 'host'} memory for {capacity:,} particle slots "
            f"and {boundary:,} boundary particles, but {free / 2**30:.1f} GiB are free on {device}; use a larger particles.spacing"
        )


def _inner_layer(shape, spacing: float):
    """The same solid shrunk by one spacing: the second boundary layer of analytic obstacles.

    Two layers keep fast particles from slipping through thin solids (one layer let
    particles into a 2-spacing box and a small mesh cube). Meshes keep one layer.
    """
    d = spacing
    if isinstance(shape, geometry.Box):
        lo, hi = np.asarray(shape.lo) + d, np.asarray(shape.hi) - d
        return geometry.Box(tuple(lo), tuple(hi)) if (hi - lo > 0.5 * d).all() else None
    if isinstance(shape, geometry.Sphere):
        return geometry.Sphere(shape.center, shape.radius - d) if shape.radius > 1.5 * d else None
    if isinstance(shape, geometry.Cylinder):
        if shape.radius > 1.5 * d and shape.height > 2.5 * d:
            axis = np.asarray(shape.axis, dtype=float)
            axis = axis / np.linalg.norm(axis)
            return geometry.Cylinder(tuple(np.asarray(shape.base_center) + d * axis), tuple(axis), shape.radius - d, shape.height - 2 * d)
        return None
    return None


class SimulationError(RuntimeError):
    """A run cannot go on; the message is one line saying what, where, when and what to change."""


def default_device() -> str:
    """'cuda' when Warp sees a CUDA device, else 'cpu'."""
    wp.init()
    return "cuda" if wp.is_cuda_available() else "cpu"


@dataclass
class StepStats:
    """Counters since the last frame (host side)."""

    steps: int = 0
    pressure_iterations: int = 0
    max_density_error: float = 0.0
    wall_seconds: float = 0.0
    pass_seconds: dict = field(default_factory=dict)


def check_block_dim(block_dim) -> int:
    """``block_dim`` if it is a valid CUDA threads-per-block count (a multiple of 32 in [32, 1024]), else ValueError."""
    if not (isinstance(block_dim, int) and 32 <= block_dim <= 1024 and block_dim % 32 == 0):
        raise ValueError(f"block_dim must be a multiple of 32 in [32, 1024], got {block_dim!r}")
    return block_dim


class Simulation:
    """One SPH run on one device.

    Parameters
    ----------
    scene : Scene
        A validated scene.
    device : str, optional
        'cpu' or 'cuda' (or 'cuda:N'); default: CUDA when present.
    profile : bool
        Synchronise after every pass and accumulate per-pass wall time in
        ``stats.pass_seconds`` (for benchmarks; slows the step; always the host loop).
    graph : bool or str, optional
        Run frames on captured graphs. ``"frame"`` (or True): a frame is one
        graph, the step loop and the PCISPH iterations device-side
        ``wp.capture_while`` loops (one launch and one host synchronisation
        per frame). ``"step"``: one graph per step, PCISPH iterating on the
        device, the host checking the time between steps. False: the host
        loop (dozens of launches and a read per PCISPH iteration per step).
        A level the device cannot capture or instantiate falls back to the
        next with a one-line warning. The fluid cell grid is built eagerly
        before each captured step (Warp's radix sort cannot run inside a
        captured CUDA graph: on an H100 the frame level failed to instantiate
        and steps captured with the build in them went wrong), so the frame
        level exists on the CPU only and CUDA gets at most the step level.
        Default: step graphs on CUDA (whole dam-break runs, method and
        conventional, ran on them on an H100: docs/performance.md, Finding 3),
        the host loop on the CPU. Scenes with emitters always use the host
        loop (emission is scheduled on the host).
    neighbor_layout : str, optional
        Memory layout of the neighbour lists, 'particle-major' or 'slot-major'
        (solver/neighbors.py); default: slot-major on CUDA, particle-major on
        the CPU. Both give the same neighbours in the same order, so the same
        frames; the choice is speed only.
    block_dim : int
        CUDA threads per block of the per-particle kernels of a step (Warp's
        default 256). Speed only (docs/performance.md, Finding 13).
    """

    def __init__(self, scene: Scene, *, device: Optional[str] = None, profile: bool = False, graph: Union[bool, str, None] = None,
                 neighbor_layout: Optional[str] = None, block_dim: int = 256):
        wp.init()
        self.scene = scene
        self.device = wp.get_device(device or default_device())
        self.profile = profile
        self.block_dim = check_block_dim(block_dim)
        if graph is None:  # CUDA: step graphs (verified over whole dam-break runs on an H100, docs/performance.md Finding 3)
            graph = "step" if self.device.is_cuda else False
        if graph not in (True, False, "frame", "step"):
            raise ValueError(f"graph must be True, False, 'frame' or 'step', got {graph!r}")
        self.graph_requested = graph is not False
        self._graph_top = self.GRAPH_STEP if graph == "step" or self.device.is_cuda else self.GRAPH_FRAME
        self.model = Model.from_scene(scene)
        self.params = self.model.params()
        self.stats = StepStats()
        self.frame_index = 0

        d = scene.particles.spacing
        lattice_estimate = sum(int(np.prod([(h - l) / d for l, h in zip(b.lo, b.hi)])) for b in scene.fluid_blocks)
        _check_memory(self.device, max(lattice_estimate, scene.particles.capacity), 0, scene)  # before any host lattice is built
        fluid_x, fluid_v = self._initial_fluid()
        self.boundary_x = self._boundary_particles()
        n0 = len(fluid_x)
        n = required_capacity(scene, n0)
        _check_memory(self.device, n, len(self.boundary_x), scene)
        self.state = State(n, self.device)
        self.reducer = Reducer(self.device)  # sums and maxima over particles (solver/reductions.py)
        self.state.load(fluid_x, fluid_v, np.arange(n0, dtype=np.int32))
        self.sources = ParticleSources(scene, self.state, self.device)

        periodic = any(self.model.periodic)
        max_nb = list_capacity(scene.particles.support_factor)
        domain = (scene.domain.lo, scene.domain.hi)
        cells = scene.solver.grid_cells_per_support
        self.fluid_nb = NeighborSearch(capacity=n, max_neighbors=max_nb, radius=self.model.support, periodic=periodic, device=self.device,
                                       bounds=domain, cells_per_radius=cells, layout=neighbor_layout)
        self.has_boundary = len(self.boundary_x) > 0
        nb = max(len(self.boundary_x), 1)
        self.bx = wp.array(self.boundary_x.astype(np.float32) if self.has_boundary else np.zeros((1, 3), np.float32), dtype=wp.vec3, device=self.device)
        self.bpsi = wp.zeros(nb, dtype=float, device=self.device)
        bnd_bounds = (self.boundary_x.min(axis=0), self.boundary_x.max(axis=0)) if self.has_boundary else domain
        self.bnd_nb = NeighborSearch(capacity=n, max_neighbors=max_nb, radius=self.model.support, periodic=periodic, device=self.device,
                                     bounds=bnd_bounds, source_capacity=nb, cells_per_radius=cells, layout=neighbor_layout)
        if self.has_boundary:
            self._init_boundary_psi(periodic)
        else:
            self.bnd_nb.lists.count.zero_()

        solver = scene.solver
        self.method = solver.method
        sound = 0.0
        if self.method == "wcsph":
            ws = solver.wcsph
            sound = ws.speed_of_sound or 10.0 * expected_max_speed(scene)
            self.tait = tait_params(
                rest_density=self.model.rest_density,
                speed_of_sound=sound,
                exponent=ws.exponent,
                background_pressure=ws.background_pressure,
                clamp_negative=ws.clamp_negative_pressure,
            )
        else:
            self.x_pred = wp.zeros(n, dtype=wp.vec3, device=self.device)  # n = capacity
            self.rho_pred = wp.zeros(n, dtype=float, device=self.device)
            self.accel_np = wp.zeros(n, dtype=wp.vec3, device=self.device)
            self.accel_p = wp.zeros(n, dtype=wp.vec3, device=self.device)
            self.error_stats = wp.zeros(2, dtype=float, device=self.device)
        self.sound_speed = sound
        self.control = StepControl()
        self.control.cfl = solver.cfl
        self.control.max_dt = solver.max_dt
        self.control.min_dt = solver.min_dt
        self.control.sound_speed = sound
        self.control.speed_floor = expected_max_speed(scene)
        self.control.viscosity = max(self.model.viscosity, self.model.boundary_viscosity)
        from .turbulence.method import TurbulenceMethod

        self.turbulence = TurbulenceMethod(self)
        self.sort_every = solver.sort_every
        self.reorder = None
        if self.sort_every > 0 or self.sources.removes:
            self._ensure_reorder()
        self.snapshot_staging = SnapshotStaging(self.device)
        visc = 0 if self.turbulence.replaces_viscosity else int(TERM_VISCOSITY)
        self.terms_full = int(TERM_PRESSURE) | visc | int(TERM_GRAVITY)
        self.terms_nonpressure = visc | int(TERM_GRAVITY)
        self.passes: list[tuple[str, Callable[[], None]]] = self._build_passes()
        self._init_graph_path()
        # density and pressure of the initial state, so frame 0 carries real fields
        self._neighbors()
        self._density()
        if self.method == "wcsph":
            self._equation_of_state()
        self.initial_compression = self._report_initial_compression()

    def _report_initial_compression(self, tolerance: float = 0.02) -> float:
        """Largest initial rho/rho0 - 1; warn (one line) when fluid starts squeezed against walls, obstacles or itself."""
        n = self.state.count
        if n == 0:
            return 0.0
        rho = self.state.rho.numpy()[:n]
        i = int(np.argmax(rho))
        excess = float(rho[i]) / self.model.rest_density - 1.0
        if excess > tolerance:
            x = self.state.x.numpy()[i]
            count = int((rho > (1.0 + tolerance) * self.model.rest_density).sum())
            warnings.warn(
                f"{count} fluid particles start compressed by more than {100 * tolerance:.0f} % (up to {100 * excess:.0f} % at "
                f"({x[0]:.4g}, {x[1]:.4g}, {x[2]:.4g}) m): fluid overlaps a wall or an obstacle; keep fluid blocks half a "
                "spacing clear of walls and obstacles, or expect a pressure jolt at the start",
                RuntimeWarning,
                stacklevel=3,
            )
        return excess

    # ------------------------------------------------------------------ set-up

    def _initial_fluid(self) -> tuple[np.ndarray, np.ndarray]:
        scene, d = self.scene, self.scene.particles.spacing
        xs, vs = [], []
        for blk in scene.fluid_blocks:
            pts = geometry.fill_box(blk.lo, blk.hi, d)
            xs.append(pts)
            vs.append(np.tile(np.asarray(blk.velocity, dtype=np.float64), (len(pts), 1)))
        x = np.concatenate(xs) if xs else np.zeros((0, 3))
        v = np.concatenate(vs) if vs else np.zeros((0, 3))
        if len(x):
            # overlapping blocks: keep one particle per lattice site
            key = np.round((x - np.asarray(scene.domain.lo)) / d * 2.0).astype(np.int64)
            _, keep = np.unique(key, axis=0, return_index=True)
            keep.sort()
            x, v = x[keep], v[keep]
        inside = np.ones(len(x), dtype=bool)
        for shape in self._obstacle_shapes():
            inside &= ~shape.contains(x, margin=0.5 * d)
        self.removed_in_obstacles = int((~inside).sum())
        x, v = x[inside], v[inside]
        if scene.initial_flow is not None and scene.initial_flow.kind == "taylor_green_3d":
            f = scene.initial_flow
            k = 2.0 * math.pi / f.wavelength
            X, Y, Z = (x[:, a] * k for a in range(3))
            v = v.copy()
            v[:, 0] += f.amplitude * np.sin(X) * np.cos(Y) * np.cos(Z)
            v[:, 1] += -f.amplitude * np.cos(X) * np.sin(Y) * np.cos(Z)
        if scene.initial_flow is not None and scene.initial_flow.kind == "taylor_green_2d":
            f = scene.initial_flow
            k = 2.0 * math.pi / f.wavelength
            lo = np.asarray(scene.domain.lo)
            px, py = (x[:, 0] - lo[0]) * k, (x[:, 1] - lo[1]) * k
            v = v.copy()
            v[:, 0] += -f.amplitude * np.cos(px) * np.sin(py)
            v[:, 1] += f.amplitude * np.sin(px) * np.cos(py)
        if len(x) == 0 and not scene.emitters:
            raise SimulationError("the scene has no fluid particles left (all fluid blocks lie inside obstacles)")
        return x, v

    def _obstacle_shapes(self) -> list:
        if not hasattr(self, "_shapes"):
            shapes = []
            for ob in self.scene.obstacles:
                if ob.shape == "box":
                    shapes.append(geometry.Box(ob.lo, ob.hi))
                elif ob.shape == "sphere":
                    shapes.append(geometry.Sphere(ob.center, ob.radius))
                elif ob.shape == "cylinder":
                    shapes.append(geometry.Cylinder(ob.base, ob.axis, ob.radius, ob.height))
                else:
                    shapes.append(geometry.TriangleMesh.from_file(self.scene.obstacle_path(ob), scale=ob.scale, translate=ob.translate))
            self._shapes = shapes
        return self._shapes

    def obstacle_meshes(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, points, triangles) surfaces of the obstacles, for output beside the series."""
        out = []
        for i, (ob, shape) in enumerate(zip(self.scene.obstacles, self._obstacle_shapes())):
            pts, tris = shape.surface_mesh(48)
            out.append((ob.name or f"obstacle_{i}_{ob.shape}", np.asarray(pts), np.asarray(tris)))
        return out

    def _boundary_particles(self) -> np.ndarray:
        scene, d = self.scene, self.scene.particles.spacing
        parts = []
        if scene.domain.walls:
            periodic = scene.domain.periodic_mask()
            # wall layer half a spacing outside each non-periodic face: fluid-wall distance = d
            lo = tuple(l if per else l - 0.5 * d for l, per in zip(scene.domain.lo, periodic))
            hi = tuple(h if per else h + 0.5 * d for h, per in zip(scene.domain.hi, periodic))
            walls = geometry.DomainWalls(lo, hi, open_top=scene.domain.open_top, periodic=periodic, layers=WALL_LAYERS)
            pts = walls.sample_surface(d)
            open_lo, open_hi = scene.domain.open_mask()
            keep = np.ones(len(pts), dtype=bool)
            for a in range(3):  # outflow faces: no wall particles beyond the face plane
                if open_lo[a]:
                    keep &= pts[:, a] > scene.domain.lo[a] - 0.25 * d
                if open_hi[a]:
                    keep &= pts[:, a] < scene.domain.hi[a] + 0.25 * d
            parts.append(pts[keep])
        for shape in self._obstacle_shapes():
            parts.append(shape.sample_surface(d))
            inner = _inner_layer(shape, d)
            if inner is not None:
                parts.append(inner.sample_surface(d))
        parts = [p for p in parts if len(p)]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def _init_boundary_psi(self, periodic: bool) -> None:
        nb = len(self.boundary_x)
        self.bnd_nb.build_grid(self.bx)
        self_search = NeighborSearch(
            capacity=nb,
            max_neighbors=list_capacity(self.scene.particles.support_factor, BOUNDARY_SELF_NEIGHBORS_AT_2D),
            radius=self.model.support,
            periodic=periodic,
            device=self.device,
            grid=self.bnd_nb.grid,
            layout=self.bnd_nb.layout,
        )
        self_search.query(self.bx, self.bx, nb, self.params)
        wp.launch(compute_boundary_psi, dim=nb, inputs=[self.bx, self_search.lists, self.params, self.bpsi], device=self.device)
        if int(self_search.overflow.numpy()[0]) > 0:
            raise SimulationError("boundary particles are sampled too densely (neighbour list overflow); check obstacle sizes against the spacing")

    # ------------------------------------------------------------------ the step

    def _build_passes(self, device_loops: bool = False) -> list[tuple[str, Callable[[], None]]]:
        """The step as named passes; ``device_loops``: PCISPH iterates in a device-side loop (graph path)."""
        # graph path: the grid build runs eagerly before each captured step (its radix sort acquires a
        # temporary buffer that a captured graph cannot own), so the captured step only queries
        neighbors = self._query_neighbors if device_loops else self._neighbors
        passes = [("time step", self._time_step), ("neighbors", neighbors), ("density", self._density)]
        if self.method == "wcsph":
            passes += [("pressure (Tait)", self._equation_of_state), ("velocity at t", self._extrapolate), ("forces", self._forces_wcsph)]
        else:
            pcisph = self._pcisph_solve_device_loop if device_loops else self._pcisph_solve
            passes += [("velocity at t", self._extrapolate), ("non-pressure forces", self._forces_nonpressure), ("pressure (PCISPH)", pcisph)]
        passes += [("kick", self._kick)]
        passes += self.turbulence.passes()
        if self.scene.emitters:
            passes.append(("emitter nozzles", lambda: self.sources.enforce_nozzles(2.0 * self.model.support)))
        passes += [("drift", self._drift)]
        if self.scene.solver.particle_shifting > 0.0:
            self.shift = wp.zeros(self.state.capacity, dtype=wp.vec3, device=self.device)
            passes.append(("particle shifting", self._shift))
        return passes

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.device, block_dim=self.block_dim)

    def _time_step(self):
        s = self.state
        self._launch(choose_time_step, 1, [self.control, self.params, s.frame_end, s.sim_time, s.max_speed, s.max_accel, s.dt, s.dt_prev, s.flags, s.last_step])

    def _neighbors(self):
        self._build_grid()
        self._query_neighbors()

    def _build_grid(self):
        """The fluid cell grid at the current positions (never inside a captured CUDA graph: see the graph path)."""
        s, n = self.state, self.state.count
        if n:
            self.fluid_nb.build_grid(s.x[:n])

    def _query_neighbors(self):
        s, n = self.state, self.state.count
        if n == 0:
            return
        self.fluid_nb.query(s.x, s.x, n, self.params, self.block_dim)
        if self.has_boundary:
            self.bnd_nb.query(self.bx, s.x, n, self.params, self.block_dim)

    def _density(self):
        s = self.state
        self._launch(compute_density, s.count, [s.x, self.fluid_nb.lists, self.bx, self.bpsi, self.bnd_nb.lists, self.params, s.rho])

    def _equation_of_state(self):
        s = self.state
        self._launch(tait_pressure, s.count, [s.rho, self.tait, s.pressure])

    def _extrapolate(self):
        s = self.state
        self._launch(extrapolate_velocity, s.count, [s.v_half, s.accel_prev, s.dt_prev, s.u])

    def _forces_wcsph(self):
        s = self.state
        self._launch(
            compute_accelerations,
            s.count,
            [s.x, s.u, s.rho, s.pressure, self.fluid_nb.lists, self.bx, self.bpsi, self.bnd_nb.lists, self.params, self.terms_full, s.accel],
        )
        self.reducer.max_length(s.accel, s.count, s.max_accel)

    def _forces_nonpressure(self):
        s = self.state
        self._launch(
            compute_accelerations,
            s.count,
            [s.x, s.u, s.rho, s.pressure, self.fluid_nb.lists, self.bx, self.bpsi, self.bnd_nb.lists, self.params, self.terms_nonpressure, self.accel_np],
        )
        self.reducer.max_length(self.accel_np, s.count, s.max_accel)

    def _pcisph_solve(self):
        s, n = self.state, self.state.count
        cfg = self.scene.solver.pcisph
        s.pressure.zero_()
        self.accel_p.zero_()
        iterations = 0
        mean_err = max_err = 0.0
        for it in range(cfg.max_iterations):
            self._pcisph_predict_correct()
            iterations = it + 1
            if iterations >= cfg.min_iterations:
                es = self.error_stats.numpy()
                mean_err, max_err = float(es[0]) / max(n, 1), float(es[1])
                if mean_err < cfg.max_density_error and max_err < cfg.max_peak_density_error:
                    break
        self._launch(add_arrays, n, [self.accel_np, self.accel_p, s.accel])
        self.stats.pressure_iterations += iterations
        self.stats.max_density_error = max(self.stats.max_density_error, mean_err)
        self.last_pcisph = (iterations, mean_err, max_err)

    def _pcisph_predict_correct(self):
        """One PCISPH iteration's launches: predict x*, rho*, correct p (error into ``error_stats``), a_p."""
        s, n = self.state, self.state.count
        clamp = 1 if self.scene.solver.pcisph.clamp_negative_pressure else 0
        self.error_stats.zero_()
        self._launch(predict_positions, n, [s.x, s.v_half, self.accel_np, self.accel_p, s.dt, self.x_pred])
        self._launch(
            correct_pressure,
            n,
            [self.x_pred, self.fluid_nb.lists, self.bx, self.bpsi, self.bnd_nb.lists, self.params, self.model.pcisph_delta_dt2, s.dt, clamp, self.rho_pred, s.pressure],
        )
        self.reducer.compression_stats(self.rho_pred, n, self.model.rest_density, self.error_stats)
        self._launch(pressure_accelerations, n, [s.x, self.rho_pred, s.pressure, self.fluid_nb.lists, self.bx, self.bpsi, self.bnd_nb.lists, self.params, self.accel_p])

    def _pcisph_iteration(self):
        """The device-loop body: one iteration, then the convergence test on the device."""
        n = self.state.count
        cfg = self.scene.solver.pcisph
        self._pcisph_predict_correct()
        self._launch(
            pcisph_loop_continue,
            1,
            [self.error_stats, n, cfg.min_iterations, cfg.max_iterations, cfg.max_density_error, cfg.max_peak_density_error,
             self.pcisph_iteration, self.pcisph_totals, self.pcisph_keep_iterating],
        )

    def _pcisph_solve_device_loop(self):
        """The PCISPH iterations of :meth:`_pcisph_solve` with the convergence test on the device (graph path)."""
        s, n = self.state, self.state.count
        s.pressure.zero_()
        self.accel_p.zero_()
        self._launch(pcisph_loop_start, 1, [self.pcisph_iteration, self.pcisph_keep_iterating])
        wp.capture_while(self.pcisph_keep_iterating, self._pcisph_iteration)
        self._launch(add_arrays, n, [self.accel_np, self.accel_p, s.accel])

    def _kick(self):
        s = self.state
        self._launch(kick, s.count, [s.v_half, s.accel, s.dt, s.v_half_prev])

    def _drift(self):
        s = self.state
        self._launch(drift, s.count, [s.x, s.v_half, s.accel, s.accel_prev, s.dt, self.params, s.flags, s.sim_time, s.step_count, s.frame_end, s.last_step])
        self.reducer.max_length(s.v_half, s.count, s.max_speed)  # the next step's CFL speed

    def _shift(self):
        s = self.state
        self._launch(particle_shift, s.count, [s.x, self.fluid_nb.lists, self.params, self.scene.solver.particle_shifting, self.shift])
        self._launch(apply_shift, s.count, [s.x, self.shift, self.params])

    def step(self) -> None:
        """One time step: every pass of :attr:`passes` in order (no host synchronisation except PCISPH's convergence test)."""
        if self.profile:
            for name, run in self.passes:
                t0 = time.perf_counter()
                run()
                wp.synchronize_device(self.device)
                self.stats.pass_seconds[name] = self.stats.pass_seconds.get(name, 0.0) + time.perf_counter() - t0
        else:
            for _, run in self.passes:
                run()
        self.stats.steps += 1

    # ------------------------------------------------------------------ the graph path

    #: graph levels, tried from the top: a whole frame (device-side step loop), one step (host loop over
    #: captured steps; PCISPH still iterates on the device), none (the host loop)
    GRAPH_FRAME, GRAPH_STEP, GRAPH_NONE = 2, 1, 0

    def _init_graph_path(self) -> None:
        """Device-side loop counters and the step's device-loop passes (see ``graph`` in the class docstring)."""
        self.graph_reason = None
        if self.graph_requested and self.scene.emitters:
            self.graph_reason = "emitters schedule particles from the host"
        elif self.graph_requested and self.profile:
            self.graph_reason = "profiling times each pass from the host"
        self.graph_level = self._graph_top if self.graph_requested and self.graph_reason is None else self.GRAPH_NONE
        self._graphs: dict = {}
        self._launched = set()  # levels whose graphs have run once (a later failure is a real error, not capability)
        self._kernels_loaded = False  # graphs are captured only once a host-loop frame has loaded every kernel
        if self.graph_level == self.GRAPH_NONE:
            return
        dev = self.device
        self.keep_stepping = wp.zeros(1, dtype=wp.int32, device=dev)
        self.frame_first_step = wp.zeros(1, dtype=wp.int64, device=dev)
        frame_dt = self.scene.output.frame_dt
        self.max_steps_per_frame = int(min(frame_dt / self.scene.solver.min_dt + 16, 2**40))
        if self.method == "pcisph":
            self.pcisph_iteration = wp.zeros(1, dtype=wp.int32, device=dev)
            self.pcisph_keep_iterating = wp.zeros(1, dtype=wp.int32, device=dev)
            self.pcisph_totals = wp.zeros(5, dtype=float, device=dev)
        self.graph_passes = self._build_passes(device_loops=True)

    @property
    def use_graph(self) -> bool:
        """Whether frames run on captured graphs (a whole frame, or one step at a time)."""
        return self.graph_level != self.GRAPH_NONE

    def _downgrade(self, err: BaseException, what: str) -> None:
        """This device cannot run graphs of this level: one warning, then the next level down."""
        detail = f"{type(err).__name__}: {' '.join(str(err).split())[:200]}"
        self.graph_level -= 1
        self.graph_reason = f"{what} failed ({detail})"
        then = "one captured graph per step" if self.graph_level == self.GRAPH_STEP else "the host loop"
        warnings.warn(f"{self.graph_reason}; running {then} instead", RuntimeWarning, stacklevel=4)

    def _graph_step(self) -> None:
        for _, run in self.graph_passes:
            run()

    def _graph_frame_body(self) -> None:
        s = self.state
        self._build_grid()  # inside the captured loop: the frame level is CPU-only (see the class docstring)
        self._graph_step()
        self._launch(
            frame_loop_continue,
            1,
            [s.last_step, s.flags, self.fluid_nb.overflow, self.bnd_nb.overflow, s.step_count, self.frame_first_step,
             wp.int64(self.max_steps_per_frame), self.keep_stepping],
        )

    def _graph_key(self) -> tuple:
        """Launch dimensions baked into a captured graph: the particle count and the instant-kernel count."""
        ik = self.turbulence.kernels
        return (self.state.count, ik.count if ik is not None else 0)

    def _graph(self, level: int):
        """The cached graph of ``level`` for the current launch dimensions, captured on first use (None: cannot).

        Nothing runs while capturing, so a failed capture changes no state."""
        key = (level, *self._graph_key())
        graph = self._graphs.get(key)
        if graph is not None:
            return graph
        s = self.state

        def frame_body():
            self._launch(frame_loop_start, 1, [s.sim_time, s.frame_end, s.step_count, self.frame_first_step, self.keep_stepping])
            wp.capture_while(self.keep_stepping, self._graph_frame_body)

        try:
            with wp.ScopedCapture(device=self.device) as capture:
                (frame_body if level == self.GRAPH_FRAME else self._graph_step)()
        except Exception as err:  # e.g. a driver without conditional graph nodes
            self._downgrade(err, "graph capture")
            return None
        if len(self._graphs) >= 8:  # instant-kernel counts change every frame: keep a few graphs, not all
            self._graphs.pop(next(iter(self._graphs)))
        self._graphs[key] = capture.graph
        return capture.graph

    def _launch_graph(self, graph) -> bool:
        """Launch ``graph``; False (and a level down) if its first launch cannot even be instantiated.

        CUDA instantiates a graph at its first launch, before anything runs, so such a failure (e.g.
        memory-allocation nodes inside a conditional body) leaves the state as it was."""
        if self.graph_level in self._launched:
            wp.capture_launch(graph)
            return True
        try:
            wp.capture_launch(graph)
        except RuntimeError as err:
            self._graphs = {k: g for k, g in self._graphs.items() if g is not graph}
            self._downgrade(err, "graph launch")
            return False
        self._launched.add(self.graph_level)
        return True

    def _read_pcisph_totals(self, frame_end: bool) -> None:
        if self.method != "pcisph":
            return
        totals = self.pcisph_totals.numpy()
        self.stats.pressure_iterations += int(round(float(totals[0])))
        if frame_end:
            self.stats.max_density_error = max(self.stats.max_density_error, float(totals[1]))
            self.last_pcisph = (int(totals[2]), float(totals[3]), float(totals[4]))
        self.pcisph_totals.zero_()

    def _step_on_graph(self) -> bool:
        """One step as the captured step graph, the fluid grid built eagerly first; False: this device cannot
        (the level went down, nothing ran) - run :meth:`step` instead."""
        graph = self._graph(self.GRAPH_STEP)
        if graph is None:
            return False
        self._build_grid()
        if not self._launch_graph(graph):
            return False
        self.stats.steps += 1
        return True

    def run_steps(self, count: int) -> None:
        """``count`` steps with no frame bookkeeping (benchmarks): captured steps replayed on the graph path."""
        on_graph = self.use_graph and self._kernels_loaded
        graph_steps = 0
        for _ in range(count):
            if on_graph and self._step_on_graph():
                graph_steps += 1
            else:
                on_graph = False
                self.step()
        self._kernels_loaded = True
        if graph_steps:
            self._read_pcisph_totals(frame_end=False)

    def _advance_frame_graph(self) -> bool:
        """The whole frame as one graph launch, counters read back once; False: this level failed (one down)."""
        graph = self._graph(self.GRAPH_FRAME)
        if graph is None:
            return False
        steps_before = int(self.state.step_count.numpy()[0])
        if not self._launch_graph(graph):
            return False
        steps = int(self.state.step_count.numpy()[0]) - steps_before
        self.stats.steps += steps
        if steps:
            self._read_pcisph_totals(frame_end=True)
        return True

    # ------------------------------------------------------------------ frames

    @property
    def time(self) -> float:
        return float(self.state.sim_time.numpy()[0])

    @property
    def particle_count(self) -> int:
        """Fluid particles now."""
        return self.state.count

    # ------------------------------------------------------------------ the public API benchmarks and analyses use

    @property
    def capacity(self) -> int:
        """Particle slots allocated (emitters fill them)."""
        return self.state.capacity

    @property
    def boundary_count(self) -> int:
        """Boundary (wall and obstacle) particles."""
        return int(len(self.boundary_x))

    @property
    def step_count(self) -> int:
        """Steps taken since the start of the run (one host read)."""
        return int(self.state.step_count.numpy()[0])

    @property
    def neighbor_layout(self) -> str:
        """'particle-major' or 'slot-major' (the neighbour lists' memory layout)."""
        return self.fluid_nb.layout

    @property
    def instant_kernels(self):
        """The large scale's instant kernels (solver/turbulence/instant_kernels.py), or None when k_L = 0."""
        return self.turbulence.kernels

    def regenerate_instant_kernels(self, seed: int) -> None:
        """New instant kernels over the current particles (Sec. 4.2), as a frame start does; no-op without a large scale."""
        if self.turbulence.kernels is not None:
            self.turbulence.kernels.regenerate(self.state.x, self.state.count, seed=seed)

    def begin_free_run(self) -> None:
        """Let :meth:`run_steps` step freely: no frame-time clamp, and this frame's instant kernels in place."""
        self.state.frame_end.assign(np.array([1.0e30], dtype=np.float64))
        self.turbulence.start_frame(self.frame_index)

    def estimated_device_bytes(self) -> int:
        """Device memory this run's arrays take (the pre-check's estimate)."""
        return estimated_bytes(self.capacity, self.boundary_count, self.scene)

    def advance_frame(self) -> None:
        """Step until the next output time (frame_index + 1) / frame_rate, then check the run's health."""
        t0 = time.perf_counter()
        target = (self.frame_index + 1) * self.scene.output.frame_dt
        self.state.frame_end.assign(np.array([target], dtype=np.float64))
        if self.sort_every > 0 and self.frame_index % self.sort_every == 0:
            self.sort_particles()
        self.turbulence.start_frame(self.frame_index)
        guard = 0
        emitting = bool(self.sources.sources)
        whole_frame = self.graph_level == self.GRAPH_FRAME and self._kernels_loaded and self._advance_frame_graph()
        if not whole_frame:  # step by step: captured steps where the step level runs, else the host loop
            graph_steps = 0
            while True:
                t = self.time
                if t >= target:
                    break
                if emitting:
                    self.sources.emit_due(t, self.model.rest_density)
                if self.graph_level == self.GRAPH_STEP and self._kernels_loaded and self._step_on_graph():
                    graph_steps += 1
                else:
                    self.step()
                guard += 1
                if guard % 64 == 0:
                    self._check_health()
            if graph_steps:
                self._read_pcisph_totals(frame_end=True)
        self._kernels_loaded = True  # the first frame runs on the host loop: every kernel is loaded before any capture
        self._check_health()
        if self.sources.removes:
            self.sources.remove_outflow(margin=self.model.support)
        self.frame_index += 1
        self.stats.wall_seconds += time.perf_counter() - t0

    def _ensure_reorder(self) -> ParticleReorder:
        """The one permutation path for cell sorting and outflow compaction (allocated on first need)."""
        if self.reorder is None:
            self.reorder = self.sources.reorder = ParticleReorder(self.state, self.turbulence.per_particle_arrays, self.device)
        return self.reorder

    def sort_particles(self) -> None:
        """Reorder the particles by fluid grid cell (solver/reorder.py); ``id`` keeps each particle's identity."""
        n = self.state.count
        if n <= 1:
            return
        self._ensure_reorder()  # a scene with sorting off may still be sorted on request
        self._build_grid()
        self.reorder.sort_by_cell(self.fluid_nb.grid, n)

    def _check_health(self) -> None:
        flags = self.state.flags.numpy()
        if flags[FLAG_NONFINITE] or flags[FLAG_OUTSIDE] or flags[FLAG_DT_COLLAPSE] or self.fluid_nb.overflow.numpy()[0] or self.bnd_nb.overflow.numpy()[0]:
            raise SimulationError(self._describe_failure(flags))

    def _describe_failure(self, flags) -> str:
        t = self.time
        step = int(self.state.step_count.numpy()[0])
        where = ""
        bad = int(flags[FLAG_BAD_PARTICLE])
        x = self.state.x.numpy()[: self.state.count]
        lo = np.asarray(self.model.domain_lo) - 2.0 * self.model.support
        hi = np.asarray(self.model.domain_hi) + 2.0 * self.model.support
        # the drift kernel's escape test: non-periodic axes, open (outflow) faces excepted
        below = (x < lo) & ~np.asarray(self.model.open_lo) & ~np.asarray(self.model.periodic)
        above = (x > hi) & ~np.asarray(self.model.open_hi) & ~np.asarray(self.model.periodic)
        dom_lo, dom_hi = np.asarray(self.model.domain_lo), np.asarray(self.model.domain_hi)
        leaving = ((x < dom_lo) & np.asarray(self.model.open_lo) | (x > dom_hi) & np.asarray(self.model.open_hi)).any(axis=1)
        outside = (~np.isfinite(x).all(axis=1)) | ((below | above).any(axis=1) & ~leaving)
        flags = np.array(flags).copy()
        if flags[FLAG_OUTSIDE]:
            flags[FLAG_OUTSIDE] = max(int(outside.sum()), 1)
        if flags[FLAG_NONFINITE]:
            u = self.state.v_half.numpy()[: self.state.count]
            flags[FLAG_NONFINITE] = max(int((~np.isfinite(x).all(axis=1) | ~np.isfinite(u).all(axis=1)).sum()), 1)
        if flags[FLAG_DT_COLLAPSE] and not (flags[FLAG_NONFINITE] or flags[FLAG_OUTSIDE]) and self.state.count:
            a = self.state.accel.numpy()[: self.state.count]
            mag = np.where(np.isfinite(a).all(axis=1), np.linalg.norm(np.nan_to_num(a), axis=1), np.inf)
            bad = int(np.argmax(mag))  # the particle with the largest acceleration set the small step
        if 0 <= bad < self.state.count:
            xb = x[bad]
            where = f" (particle {int(self.state.ids.numpy()[bad])} at ({xb[0]:.4g}, {xb[1]:.4g}, {xb[2]:.4g}) m)"
        if flags[FLAG_NONFINITE]:
            what = f"{int(flags[FLAG_NONFINITE])} particles got non-finite positions or velocities{where}"
        elif flags[FLAG_OUTSIDE]:
            what = f"{int(flags[FLAG_OUTSIDE])} particles left the domain through a wall{where}"
        elif flags[FLAG_DT_COLLAPSE]:
            what = f"the time step fell below solver.min_dt = {self.scene.solver.min_dt:g} s (speeds or accelerations exploded; largest acceleration{where})"
        else:
            what = "particles clumped beyond the neighbour-list capacity"
        return self._unstable_message(what, step, t)

    def _unstable_message(self, what: str, step: int, t: float) -> str:
        return f"simulation unstable: {what} at step {step}, t = {t:.5g} s; try a smaller solver.cfl (now {self.scene.solver.cfl:g}) or a smaller time step"

    def _nonfinite_frame_message(self, x: np.ndarray, u: np.ndarray, ids: np.ndarray, step: int, t: float) -> str:
        """The detector's message for a frame whose own copy is not finite (built from that copy alone: it may
        run on the writer thread while the solver steps on)."""
        bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(u).all(axis=1))
        k = int(np.argmax(bad))
        if np.isfinite(x[k]).all():
            where = f" (particle {int(ids[k])} at ({x[k][0]:.4g}, {x[k][1]:.4g}, {x[k][2]:.4g}) m)"
        else:
            where = f" (particle {int(ids[k])})"
        return self._unstable_message(f"{int(bad.sum())} particles got non-finite positions or velocities{where}", step, t)

    def frame(self) -> Frame:
        """The current state as host arrays (velocity at the frame time, u_t ~ u_{t-1/2} + dt/2 a_{t-1})."""
        return self.snapshot().result()

    def snapshot(self, timing=None) -> PendingFrame:
        """Start copying the current frame to the host and return at once (solver/snapshot.py).

        The step may go on while the copies run; ``result()`` (on a writer thread, say) waits for them and
        assembles the :class:`Frame` of :meth:`frame`. ``timing``: a pair of CUDA timing events that the
        copies are recorded between (``turbsph bench speed``).
        """
        s, n = self.state, self.state.count
        step = int(s.step_count.numpy()[0])  # scalars first: a host read after the copies would wait for them
        dt = float(s.dt.numpy()[0])
        t = self.time
        self._launch(extrapolate_velocity, n, [s.v_half, s.accel_prev, s.dt, s.u])
        fields = {"x": s.x, "u": s.u, "rho": s.rho, "pressure": s.pressure, "ids": s.ids}
        fields.update({f"vorticity_{name}": arr for name, arr in self.turbulence.output_arrays().items()})
        claim = self.snapshot_staging.copy(fields, n, timing=timing)
        field_data = {
            "scene": self.scene.name,
            "solver": self.method,
            "spacing": self.model.spacing,
            "support_radius": self.model.support,
            "particle_mass": self.model.mass,
            "dt": dt,
        }
        if self.sources.active:
            field_data.update({"emitted": self.sources.emitted, "removed": self.sources.removed, "capacity": s.capacity})
        index, wanted = self.frame_index, self.scene.output.fields

        def assemble() -> Frame:
            host = dict(claim.wait())
            x, u, ids = host.pop("x"), host.pop("u"), host.pop("ids")
            if not (np.isfinite(x).all() and np.isfinite(u).all()):
                raise SimulationError(self._nonfinite_frame_message(x, u, ids, step, t))
            point_data = {"velocity": u, "speed": vector_magnitude(u), "density": host.pop("rho"), "pressure": host.pop("pressure"), "id": ids}
            for name, w in host.items():  # the carried vorticity of each scale (Eq. 12), large / normal / small
                point_data[name] = w
                point_data[f"{name}_magnitude"] = vector_magnitude(w)
            if wanted:
                point_data = {k: v for k, v in point_data.items() if k in wanted}
            return Frame(index=index, time=t, step=step, positions=x, point_data=point_data, field_data=field_data)

        return PendingFrame(index, t, step, n, assemble, on_drop=claim.release)

    @property
    def writes_kernel_series(self) -> bool:
        """Whether the scene asks for the instant kernels as their own series (Figure 4)."""
        return self.scene.turbulence.kernel_output and self.turbulence.kernels is not None

    def kernel_frame(self) -> Frame:
        """The instant kernels of the current frame: positions, u_L, rho_L, omega_L (Eq. 5)."""
        ik = self.turbulence.kernels
        k = ik.count
        omega = ik.omega.numpy()[:k].copy()
        point_data = {
            "velocity": ik.u.numpy()[:k].copy(),
            "density": ik.rho.numpy()[:k].copy(),
            "vorticity_large": omega,
            "vorticity_large_magnitude": np.linalg.norm(omega, axis=1).astype(np.float32),
        }
        field_data = {"scene": self.scene.name, "kernel_radius": ik.radius, "kernel_min_distance": ik.min_distance, "particles": self.state.count}
        return Frame(index=self.frame_index, time=self.time, step=int(self.state.step_count.numpy()[0]), positions=ik.centers_numpy(), point_data=point_data, field_data=field_data)

    def reset_stats(self) -> StepStats:
        old, self.stats = self.stats, StepStats()
        return old

    # ------------------------------------------------------------------ checkpoints (solver/checkpoint.py writes them)

    _STATE_VEC3 = ("x", "v_half", "v_half_prev", "u", "accel", "accel_prev")
    _STATE_FLOAT = ("rho", "pressure")
    _STATE_SCALARS = ("sim_time", "step_count", "frame_end", "dt", "dt_prev", "max_speed", "max_accel", "flags", "last_step")

    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything a later step reads, as host numpy arrays keyed ``group.name`` (a checkpoint).

        Per-particle arrays are cut at the particle count; device scalars keep
        their dtype, so :meth:`load_state_dict` restores the run bit for bit on
        the same device. Derived arrays (neighbour lists, PCISPH scratch, computed
        vorticity) are not stored: every step rebuilds them before reading them.
        """
        import hashlib

        s, n = self.state, self.state.count
        out: dict[str, np.ndarray] = {}
        for name in self._STATE_VEC3 + self._STATE_FLOAT + ("ids",):
            out[f"state.{name}"] = getattr(s, name).numpy()[:n].copy()
        for name in self._STATE_SCALARS:
            out[f"state.{name}"] = getattr(s, name).numpy().copy()
        out["sim.frame_index"] = np.array(self.frame_index, dtype=np.int64)
        out["sim.count"] = np.array(n, dtype=np.int64)
        out["sim.capacity"] = np.array(s.capacity, dtype=np.int64)
        out["sim.boundary_sha256"] = np.frombuffer(hashlib.sha256(np.ascontiguousarray(self.boundary_x, dtype=np.float64).tobytes()).digest(), dtype=np.uint8).copy()
        src = self.sources
        out["emitter.emitted"] = np.array(src.emitted, dtype=np.int64)
        out["emitter.removed"] = np.array(src.removed, dtype=np.int64)
        out["emitter.next_id"] = np.array(src.next_id, dtype=np.int64)
        out["emitter.capacity_reached"] = np.array(src.capacity_reached, dtype=np.bool_)
        out["emitter.next_time"] = np.array([so.next_time for so in src.sources], dtype=np.float64)
        for name, scale in self.turbulence.scales.items():
            out[f"turbulence.carried.{name}"] = scale.carried.numpy()[:n].copy()
        ik = self.turbulence.kernels
        if ik is not None:
            k = ik.count
            out["kernels.count"] = np.array(k, dtype=np.int64)
            out["kernels.generations"] = np.array(ik.generations, dtype=np.int64)
            out["kernels.centers"] = ik.sampler.samples.numpy()[:k].copy()
            out["kernels.volume"] = ik.volume.numpy()[:k].copy()
        return out

    def load_state_dict(self, data) -> None:
        """Restore a :meth:`state_dict` into this simulation (built from the same scene).

        Raises
        ------
        ValueError
            With a one-line message when the data does not fit this simulation
            (other capacity, boundary, emitters, vorticity scales or instant kernels).
        """
        import hashlib

        def get(key):
            try:
                return np.asarray(data[key])
            except KeyError:
                raise ValueError(f"checkpoint lacks {key!r}") from None

        s = self.state
        capacity, n = int(get("sim.capacity")), int(get("sim.count"))
        if capacity != s.capacity:
            raise ValueError(f"checkpoint capacity {capacity} differs from this scene's {s.capacity} particles")
        if not 0 <= n <= capacity:
            raise ValueError(f"checkpoint particle count {n} is outside 0..{capacity}")
        digest = hashlib.sha256(np.ascontiguousarray(self.boundary_x, dtype=np.float64).tobytes()).digest()
        if get("sim.boundary_sha256").tobytes() != digest:
            raise ValueError("the boundary particles differ from the checkpoint's (a mesh file or the geometry code changed)")
        next_time = get("emitter.next_time")
        if len(next_time) != len(self.sources.sources):
            raise ValueError(f"checkpoint has {len(next_time)} emitters, the scene {len(self.sources.sources)}")
        scales = sorted(k.rsplit(".", 1)[1] for k in data.keys() if k.startswith("turbulence.carried."))
        if scales != sorted(self.turbulence.scales):
            raise ValueError(f"checkpoint vorticity scales {scales} differ from the scene's {sorted(self.turbulence.scales)}")
        ik = self.turbulence.kernels
        if ("kernels.count" in data.keys()) != (ik is not None):
            raise ValueError("checkpoint and scene disagree on instant kernels (turbulence.large.k)")

        def per_particle(key, dtype, width):
            a = get(key)
            shape = (n, width) if width else (n,)
            if a.shape != shape or a.dtype != dtype:
                raise ValueError(f"checkpoint array {key!r} has shape {a.shape} {a.dtype}, expected {shape} {np.dtype(dtype)}")
            out = np.zeros((capacity,) + shape[1:], dtype=dtype)
            out[:n] = a
            return out

        staged = {}
        for name in self._STATE_VEC3:
            staged[name] = per_particle(f"state.{name}", np.float32, 3)
        for name in self._STATE_FLOAT:
            staged[name] = per_particle(f"state.{name}", np.float32, 0)
        staged["ids"] = per_particle("state.ids", np.int32, 0)
        scalars = {}
        for name in self._STATE_SCALARS:
            a, want = get(f"state.{name}"), getattr(s, name)
            if a.shape != tuple(want.shape) or a.dtype != want.numpy().dtype:
                raise ValueError(f"checkpoint scalar {name!r} has shape {a.shape} {a.dtype}, expected {tuple(want.shape)} {want.numpy().dtype}")
            scalars[name] = a
        carried = {name: per_particle(f"turbulence.carried.{name}", np.float32, 3) for name in self.turbulence.scales}
        if ik is not None:
            k = int(get("kernels.count"))
            centers, volume = get("kernels.centers"), get("kernels.volume")
            if not 0 <= k <= ik.capacity or centers.shape != (k, 3) or volume.shape != (k,):
                raise ValueError(f"checkpoint instant kernels ({k}) do not fit this scene's capacity {ik.capacity}")

        # everything checked: write the device arrays
        for name, arr in staged.items():
            getattr(s, name).assign(arr)
        for name, arr in scalars.items():
            getattr(s, name).assign(arr)
        s.count = n
        for name, arr in carried.items():
            self.turbulence.scales[name].carried.assign(arr)
        src = self.sources
        src.emitted, src.removed, src.next_id = int(get("emitter.emitted")), int(get("emitter.removed")), int(get("emitter.next_id"))
        src.capacity_reached = bool(get("emitter.capacity_reached"))
        for so, t in zip(src.sources, next_time):
            so.next_time = float(t)
        if ik is not None:
            ik.count = k
            ik.generations = int(get("kernels.generations"))
            ik.sampler.count.assign(np.array([k], dtype=np.int32))
            if k:
                pad = np.zeros((ik.sampler.capacity, 3), dtype=np.float32)
                pad[:k] = centers
                ik.sampler.samples.assign(pad)
                vol = np.zeros(ik.capacity, dtype=np.float32)
                vol[:k] = volume
                ik.volume.assign(vol)
                ik.grid.build(ik.sampler.samples[:k], ik.radius)
        self.frame_index = int(get("sim.frame_index"))
        self.fluid_nb.overflow.zero_()
        self.bnd_nb.overflow.zero_()
        self.stats = StepStats()
