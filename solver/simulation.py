"""A simulation built from a scene: the components, the list of passes of one step, and frames out.

``Simulation(scene).step()`` runs one time step as the paper's Figure 1 (see
``docs/architecture.md``); ``advance_frame()`` steps to the next output time;
``frame()`` hands the current state out as a host :class:`~solver.frame.Frame`.
This module is wiring only. The components, each in its own module:

- :class:`~solver.boundary.Boundary`: wall and obstacle particles, psi_b, the fluid->boundary lists;
- the pressure solver (:mod:`turbsph.solver.pressure`): WCSPH, PCISPH or DFSPH, a pass provider owning its scratch;
- :class:`~solver.turbulence.method.TurbulenceMethod`: the paper's method, a pass provider;
- :class:`~solver.graph.GraphRunner`: captured step/frame graphs, their cache and fallback;
- :class:`~solver.health.HealthCheck`: the detector and its messages;
- :mod:`turbsph.solver.checkpoint`: the state as named arrays, and back; :mod:`turbsph.solver.memory`: the pre-check.

The step is assembled once from the scene (a list of named passes): a term the scene does not use is
not in the list, so it costs no launch and no memory.
"""

from __future__ import annotations

import time
import warnings
from typing import Optional, Union

import numpy as np
import warp as wp

from . import graph as graphs
from .advection import StepControl, apply_shift, choose_time_step, drift, extrapolate_velocity, kick, particle_shift
from .boundary import Boundary
from .density import compute_density, compute_density_and_gradients, compute_density_surface_carried
from .emitter import ParticleSources, required_capacity
from .frame import Frame, PendingFrame
from .health import HealthCheck, SimulationError, nonfinite_frame_message
from .initial_state import initial_fluid, lattice_estimate
from .memory import check_memory, estimated_bytes
from .model import Model, expected_max_speed
from .neighbors import NeighborSearch
from .passes import Launcher, Pass, StepStats
from .pressure import solver_class
from .reductions import Reducer
from .reorder import ParticleReorder
from .scene import Scene
from .snapshot import SnapshotStaging, vector_magnitude
from .state import State
from .turbulence.method import TurbulenceMethod

__all__ = ["Simulation", "SimulationError", "StepStats", "check_block_dim", "default_device", "estimated_bytes"]

INITIAL_COMPRESSION_TOLERANCE = 0.02  # warn when fluid starts squeezed by more than this
#: written into every frame's field data, so a ParaView user finds each field's unit in the file itself
POINT_FIELD_UNITS = ("velocity [m/s] u at the frame time (Hermite, Eq. 2, where turbulence.hermite is on); speed [m/s]; density [kg/m^3]; pressure [Pa]; id [-] stable particle id; "
                     "vorticity_large, vorticity_normal [1/s] the carried vorticity of Eq. 12 (instant kernels, SPH curl); "
                     "vorticity_small [m/s^3] |div tau| curl u' (Eq. 11); *_magnitude: the vector's length in its unit")


def default_device() -> str:
    """'cuda' when Warp sees a CUDA device, else 'cpu'."""
    wp.init()
    return "cuda" if wp.is_cuda_available() else "cpu"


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
        Run frames on captured graphs (solver/graph.py). ``"frame"`` (or True): a frame is one graph
        (CPU; CUDA gets the step level); ``"step"``: one graph per step; False: the host loop.
        Default: step graphs on CUDA (whole dam-break runs, method and conventional, ran on them on an
        H100), the host loop on the CPU. Scenes with emitters always use the host loop (emission is
        scheduled on the host).
    neighbor_layout : str, optional
        Memory layout of the neighbour lists, 'particle-major' or 'slot-major' (solver/neighbors.py);
        default: slot-major on CUDA, particle-major on the CPU. Same frames either way; speed only.
    block_dim : int
        CUDA threads per block of the per-particle kernels of a step (Warp's default 256). Speed only.
    """

    GRAPH_FRAME, GRAPH_STEP, GRAPH_NONE = graphs.GRAPH_FRAME, graphs.GRAPH_STEP, graphs.GRAPH_NONE

    def __init__(self, scene: Scene, *, device: Optional[str] = None, profile: bool = False, graph: Union[bool, str, None] = None,
                 neighbor_layout: Optional[str] = None, block_dim: int = 256):
        wp.init()
        self.scene = scene
        self.device = wp.get_device(device or default_device())
        self.profile = profile
        self.block_dim = check_block_dim(block_dim)
        if graph is None:
            graph = "step" if self.device.is_cuda else False
        if graph not in (True, False, "frame", "step"):
            raise ValueError(f"graph must be True, False, 'frame' or 'step', got {graph!r}")
        self.launch = Launcher(self.device, self.block_dim)
        self.model = model = Model.from_scene(scene)
        self.params = model.params()
        self.stats = StepStats()
        self.frame_index = 0

        # host set-up first: the memory pre-check runs before any device allocation
        check_memory(self.device, scene, model, max(lattice_estimate(scene), scene.particles.capacity), 0)
        self.boundary = Boundary(scene, model)
        fluid_x, fluid_v, self.removed_in_obstacles = initial_fluid(scene, self.boundary.shapes)
        fluid_x = solver_class(scene.solver.method).initial_positions(scene, model, fluid_x)  # WCSPH: compressed to its start density
        n0 = len(fluid_x)
        capacity = required_capacity(scene, n0, model.spacing)
        check_memory(self.device, scene, model, capacity, self.boundary.count)

        self.state = s = State(capacity, self.device)
        self.reducer = Reducer(self.device)  # sums and maxima over particles (solver/reductions.py)
        s.load(fluid_x, fluid_v, np.arange(n0, dtype=np.int32))
        self.sources = ParticleSources(scene, model.spacing, s, self.device)
        periodic = any(model.periodic)
        domain = (scene.domain.lo, scene.domain.hi)
        cells = scene.solver.grid_cells_per_support
        self.fluid_nb = NeighborSearch(capacity=capacity, max_neighbors=model.neighbor_capacity, radius=model.support, periodic=periodic,
                                       device=self.device, bounds=domain, cells_per_radius=cells, layout=neighbor_layout)
        self.boundary.allocate(self.device, self.params, fluid_capacity=capacity, periodic=periodic, cells_per_radius=cells,
                               layout=neighbor_layout, domain=domain)
        self.boundary.share_fluid_grid(self.fluid_nb, self.params, periodic=periodic)

        self.turbulence = TurbulenceMethod(scene.turbulence, model=model, params=self.params, state=s, fluid=self.fluid_nb,
                                           boundary=self.boundary, launch=self.launch, periodic=periodic)
        self.pressure = solver_class(scene.solver.method)(
            scene, model, state=s, params=self.params, fluid=self.fluid_nb, boundary=self.boundary, reducer=self.reducer,
            launch=self.launch, stats=self.stats, viscosity_in_forces=not self.turbulence.replaces_viscosity,
            external=self.turbulence.pending_external_force)
        if getattr(self.pressure, "gradient_cache", None) is not None:  # DFSPH; PCISPH on the CPU with the method: the walks read them
            self.turbulence.read_slot_gradients(lambda: self.pressure.gradient_cache)
        self.method = self.pressure.name
        self.sound_speed = self.pressure.sound_speed
        self.control = self._step_control()
        self.health = HealthCheck(s, model, scene.solver.cfl, scene.solver.min_dt, [self.fluid_nb.overflow, *self.boundary.overflow_flags])
        self.frame_wall_net = 0  # particle-steps the wall net stopped in the steps to the current frame
        self.wall_net_warned = False
        self.sort_every = scene.solver.sort_every
        self.reorder = None
        if self.sort_every > 0 or self.sources.removes:
            self._ensure_reorder()
        self.snapshot_staging = SnapshotStaging(self.device)
        self.shift = wp.zeros(capacity, dtype=wp.vec3, device=self.device) if scene.solver.particle_shifting > 0.0 else None
        self.passes: list[Pass] = self._build_passes()
        # the step's first half (to u_t and the forces at x_t; frames are taken after it); the rest (the continuity
        # density, the drift, the shifting) moves the particles to t + dt
        self.first_half_count = len(self.passes) - len(self.pressure.before_drift_passes()) - (2 if self.shift is not None else 1)
        self.mid_step = False  # the first half of the step from the current time has run: frames are taken here
        self._lists_stale = False  # neighbour lists not built at the current positions (after a checkpoint's load)
        self.graphs = self._graph_runner(graph)
        # density and pressure of the initial state, so frame 0 carries real fields
        self._neighbors()
        if not self.device.is_cuda and self.graphs.level == graphs.GRAPH_NONE:
            self._fit_neighbor_lists()
        self._density()
        self.initial_compression = self._report_initial_compression()  # of the summed density, whichever the solver carries
        self.pressure.initial_pressure()

    def _step_control(self) -> StepControl:
        solver = self.scene.solver
        control = StepControl()
        control.cfl = solver.cfl
        control.max_dt = solver.max_dt
        control.min_dt = solver.min_dt
        control.sound_speed = self.sound_speed
        control.speed_floor = expected_max_speed(self.scene)
        control.viscosity = max(self.model.viscosity, self.model.boundary_viscosity) / self.model.viscosity_moment  # the applied coefficient
        return control

    def _graph_runner(self, graph) -> graphs.GraphRunner:
        reason = None
        if graph is not False and self.scene.emitters:
            reason = "emitters schedule particles from the host"
        elif graph is not False and self.profile:
            reason = "profiling times each pass from the host"
        top = graphs.GRAPH_STEP if graph == "step" or self.device.is_cuda else graphs.GRAPH_FRAME
        level = top if graph is not False and reason is None else graphs.GRAPH_NONE
        step_passes = []
        if level != graphs.GRAPH_NONE:
            self.pressure.enable_device_loop()
            step_passes = self._build_passes(device_loops=True)
        ik = self.turbulence.kernels
        return graphs.GraphRunner(
            state=self.state, launch=self.launch, top_level=level, step_passes=step_passes, first_half_count=self.first_half_count,
            build_grid=self._build_grid,
            overflow_flags=[self.fluid_nb.overflow, *self.boundary.overflow_flags],
            key=lambda: (self.state.count, ik.count if ik is not None else 0),
            max_steps_per_frame=int(min(self.scene.output.frame_dt / self.scene.solver.min_dt + 16, 2**40)),
            read_totals=self.pressure.read_device_totals, reason=reason)

    def _report_initial_compression(self) -> float:
        """Largest initial rho/rho0 - 1; warn (one line) when fluid starts squeezed against walls, obstacles or itself."""
        n, tolerance = self.state.count, INITIAL_COMPRESSION_TOLERANCE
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

    # ------------------------------------------------------------------ the step

    def _build_passes(self, device_loops: bool = False) -> list[Pass]:
        """The step as named passes (the paper's Figure 1); ``device_loops``: the graph path's variant.

        On the graph path the fluid grid is built eagerly before each captured step (its radix sort
        acquires a temporary buffer that a captured graph cannot own), so the captured step only queries.
        """
        neighbors = self._query_neighbors if device_loops else self._neighbors
        passes = [("time step", self._time_step), ("neighbors", neighbors)]
        if self.pressure.sums_density:  # else the continuity equation carries it (WCSPH, before the drift)
            passes.append(("density", self._density))
        passes += self.pressure.density_passes(device_loops)  # DFSPH: its factor and divergence-free solve
        passes += [("velocity at t", self._extrapolate)]
        passes += self.pressure.passes(device_loops)
        passes += [("kick", self._kick)]
        passes += self.turbulence.passes()
        if self.scene.emitters:
            passes.append(("emitter nozzles", lambda: self.sources.enforce_nozzles(2.0 * self.model.support)))
        passes += self.pressure.before_drift_passes(device_loops)
        passes += [("drift", self._drift)]
        if self.shift is not None:
            passes.append(("particle shifting", self._shift))
        return passes

    def _time_step(self):
        s = self.state
        self.launch(choose_time_step, 1, [self.control, self.params, s.frame_end, s.sim_time, s.max_speed, s.max_accel, s.dt, s.dt_prev, s.flags, s.last_step])

    def _neighbors(self):
        self._build_grid()
        self._query_neighbors()

    def _fit_neighbor_lists(self) -> None:
        """The CPU's host loop: neighbour lists sized to what they hold and grown on demand (NeighborSearch.fit); the
        per-slot caches follow them (their resize hooks). Captured graphs hold the arrays, so they keep the full size."""
        self.fluid_nb.fit(self.state.count)
        self.boundary.fit_lists(self.state.count)

    def _build_grid(self):
        """The fluid cell grid at the current positions (never inside a captured CUDA graph: solver/graph.py)."""
        s, n = self.state, self.state.count
        self.fluid_nb.build_grid(s.x[:n])  # also with no particle: the walks that read the grid (the large scale's gather) then find none

    def _query_neighbors(self):
        s, n = self.state, self.state.count
        if n == 0:
            return
        self.fluid_nb.query(s.x, s.x, n, self.params, self.block_dim)
        self.boundary.query(s.x, n, self.params, self.block_dim)

    def _density(self):
        s, b = self.state, self.boundary
        offset = self.pressure.surface_offset
        max_offset = self.model.max_surface_offset
        cache = getattr(self.pressure, "gradient_cache", None)
        if cache is not None:  # DFSPH: the same density, and the step's V grad W per neighbour slot in the same walk
            self.launch(compute_density_and_gradients, s.count,
                        [s.x, self.fluid_nb.lists, b.x, b.psi, b.lists, self.params, 0 if offset is None else 1, max_offset,
                         s.rho if offset is None else offset,  # on the summation the offset array is never read: any float array
                         *cache, s.rho])
        elif offset is None:
            self.launch(compute_density, s.count, [s.x, self.fluid_nb.lists, b.x, b.psi, b.lists, self.params, s.rho])
        else:  # PCISPH with the surface-carried density
            self.launch(compute_density_surface_carried, s.count, [s.x, self.fluid_nb.lists, b.x, b.psi, b.lists, self.params, max_offset, offset, s.rho])

    def _extrapolate(self):
        s = self.state
        self.launch(extrapolate_velocity, s.count, [s.v_half, s.accel_prev, s.dt_prev, s.u])

    def _kick(self):
        s = self.state
        self.launch(kick, s.count, [s.v_half, s.accel, s.dt, s.v_half_prev])

    def _drift(self):
        s = self.state
        self.launch(drift, s.count, [s.x, s.v_half, s.accel, s.accel_prev, s.dt, self.params, s.flags, s.sim_time, s.step_count, s.frame_end, s.last_step])
        self.reducer.max_length(s.v_half, s.count, s.max_speed)  # the next step's CFL speed

    def _shift(self):
        s = self.state
        self.launch(particle_shift, s.count, [s.x, self.fluid_nb.lists, self.params, self.scene.solver.particle_shifting, self.shift])
        self.launch(apply_shift, s.count, [s.x, self.shift, self.params])

    def _run_passes(self, passes) -> None:
        if self.profile:
            for name, run in passes:
                t0 = time.perf_counter()
                run()
                wp.synchronize_device(self.device)
                self.stats.pass_seconds[name] = self.stats.pass_seconds.get(name, 0.0) + time.perf_counter() - t0
        else:
            for _, run in passes:
                run()

    def step(self) -> None:
        """One time step on the host loop: every pass of :attr:`passes` in order (no host synchronisation except
        PCISPH's convergence test). Where a frame left the step half done (:attr:`mid_step`), its second half."""
        if self.mid_step:
            self._finish_step()
            return
        self._run_passes(self.passes)
        self.stats.steps += 1

    def _begin_step(self) -> None:
        """The first half of the step from the current time (to u_t, the forces and the densities at x_t): the frame
        taken now sees the Hermite u_t (Section 3.2) and the fields of the frame's positions."""
        if self._graphs_ready(graphs.GRAPH_STEP) and self.graphs.step("first_half"):
            self.pressure.read_device_totals(False)  # its solve's iterations, into this frame's counters
        else:
            self._run_passes(self.passes[: self.first_half_count])
        self.mid_step = True

    def _finish_step(self) -> None:
        """The second half of the step :meth:`_begin_step` began: the continuity density, the drift, the shifting."""
        if self._lists_stale:  # after a checkpoint's load: the shifting and the continuity rate walk the lists
            if self.shift is not None or self.pressure.before_drift_passes():
                self._neighbors()
            self._lists_stale = False
        if not (self._graphs_ready(graphs.GRAPH_STEP) and self.graphs.step("second_half")):
            self._run_passes(self.passes[self.first_half_count:])
        self.mid_step = False
        self.stats.steps += 1

    def _graphs_ready(self, level: int) -> bool:
        return self.graphs.level == level and self.graphs.kernels_loaded

    def _graph_step(self) -> bool:
        """One captured step where the graph path can run one now (False: run :meth:`step`)."""
        if self.graphs.level == graphs.GRAPH_NONE or not self.graphs.kernels_loaded or not self.graphs.step():
            return False
        self.stats.steps += 1
        return True

    def run_steps(self, count: int) -> None:
        """``count`` steps with no frame bookkeeping (benchmarks): captured steps replayed on the graph path (a step a
        frame left half done counts as one)."""
        on_graph, graph_steps = True, 0
        for _ in range(count):
            if self.mid_step:
                self._finish_step()
            elif on_graph and self._graph_step():
                graph_steps += 1
            else:
                on_graph = False
                self.step()
        self.graphs.kernels_loaded = True
        if graph_steps:
            self.pressure.read_device_totals(False)

    # ------------------------------------------------------------------ frames

    @property
    def graph_level(self) -> int:
        """The graph level frames run on now (:data:`GRAPH_FRAME`, :data:`GRAPH_STEP` or :data:`GRAPH_NONE`)."""
        return self.graphs.level

    @property
    def graph_reason(self):
        """Why frames do not run on (higher-level) graphs, or None."""
        return self.graphs.reason

    @property
    def use_graph(self) -> bool:
        """Whether frames run on captured graphs (a whole frame, or one step at a time)."""
        return self.graphs.active

    @property
    def last_pcisph(self) -> tuple:
        """(iterations, mean compression, peak compression) of the last PCISPH solve."""
        return getattr(self.pressure, "last", (0, 0.0, 0.0))

    @property
    def time(self) -> float:
        """Simulated time [s] (one host read)."""
        return float(self.state.sim_time.numpy()[0])

    def _begin_frame(self, index: int) -> None:
        """Before the steps of frame ``index`` + 1: its end time, the cell sort, the turbulence's per-frame work."""
        self.state.frame_end.assign(np.array([(index + 1) * self.scene.output.frame_dt], dtype=np.float64))
        if self.sort_every > 0 and index % self.sort_every == 0:
            self.sort_particles()
        self.turbulence.start_frame(index)

    def advance_frame(self) -> None:
        """Step to the next output time (frame_index + 1) / frame_rate, check the run's health, then begin the next
        step (its first half: :meth:`_begin_step`), so that the frame taken now holds u_t, rho and p at its positions.

        The sequence of passes is that of whole steps: the next call finishes that step first."""
        t0 = time.perf_counter()
        target = (self.frame_index + 1) * self.scene.output.frame_dt
        if self.mid_step:
            self._finish_step()
        else:
            self._begin_frame(self.frame_index)
        emitting = bool(self.sources.sources)
        whole_frame = None
        if self.time < target and self.graphs.level == graphs.GRAPH_FRAME and self.graphs.kernels_loaded:
            whole_frame = self.graphs.frame()
        if whole_frame is not None:
            self.stats.steps += whole_frame
        else:  # step by step: captured steps where the step level runs, else the host loop
            graph_steps, guard = 0, 0
            while True:
                t = self.time
                if t >= target:
                    break
                if emitting:
                    self.sources.emit_due(t, self.model.rest_density)
                if self._graph_step():
                    graph_steps += 1
                else:
                    self.step()
                guard += 1
                if guard % 64 == 0:
                    self.health.check()
            if graph_steps:
                self.pressure.read_device_totals(True)
        self.graphs.kernels_loaded = True  # the first frame runs on the host loop: every kernel is loaded before any capture
        self.health.check()
        self._report_wall_net()
        if self.sources.removes:
            self.sources.remove_outflow(margin=self.model.support)
        self.frame_index += 1
        self._begin_frame(self.frame_index)
        if emitting:
            self.sources.emit_due(self.time, self.model.rest_density)
        self._begin_step()
        self.stats.wall_seconds += time.perf_counter() - t0

    def _report_wall_net(self) -> None:
        """The frame's netted particle-steps (solver/advection.py's wall net), for its field data; the run's first ones
        also as a one-line warning (the walls let fluid through there: a finer spacing or a smaller CFL)."""
        netted, where = self.health.end_frame()
        self.frame_wall_net = netted
        if netted and not self.wall_net_warned:
            self.wall_net_warned = True
            at = f" (one of them: particle {where[0]}, at ({where[1][0]:.4g}, {where[1][1]:.4g}, {where[1][2]:.4g}) m at the frame's end)" if where else ""
            warnings.warn(f"the wall net stopped {netted} particle-steps at a wall's first layer in frame {self.frame_index + 1}{at}: "
                          "the walls' pressure did not hold the fluid there; the run goes on (each frame's count: field data "
                          "wall_net; the run's: run.json), or try a finer particles.spacing or a smaller solver.cfl",
                          RuntimeWarning, stacklevel=3)

    def _ensure_reorder(self) -> ParticleReorder:
        """The one permutation path for cell sorting and outflow compaction (allocated on first need)."""
        if self.reorder is None:
            self.reorder = self.sources.reorder = ParticleReorder(self.state, self.turbulence.per_particle_arrays, self.device,
                                                                  extra_float=lambda: list(self.pressure.carried_arrays().values()))
        return self.reorder

    def sort_particles(self) -> None:
        """Reorder the particles by fluid grid cell (solver/reorder.py); ``id`` keeps each particle's identity."""
        if self.state.count <= 1:
            return
        self._ensure_reorder()  # a scene with sorting off may still be sorted on request
        self._build_grid()
        self.reorder.sort_by_cell(self.fluid_nb.grid, self.state.count)

    def frame(self) -> Frame:
        """The current state as host arrays: after :meth:`advance_frame` the fields of the frame time (u_t Hermite where
        on); between whole steps (the start, after :meth:`step`) u_t ~ u_{t-1/2} + dt/2 a_{t-1}."""
        return self.snapshot().result()

    def snapshot(self, timing=None) -> PendingFrame:
        """Start copying the current frame to the host and return at once (solver/snapshot.py).

        The step may go on while the copies run; ``result()`` (on a writer thread, say) waits for them and
        assembles the :class:`Frame` of :meth:`frame`. ``timing``: a pair of CUDA timing events that the
        copies are recorded between (``turbsph bench speed``).
        """
        s, n = self.state, self.state.count
        step = self.step_count  # scalars first: a host read after the copies would wait for them
        dt = float((s.dt_prev if self.mid_step else s.dt).numpy()[0])  # the last whole step's
        t = self.time
        cfl = self.scene.solver.cfl
        if not self.mid_step:  # between whole steps (the start, or after step()): u_t ~ u_{t-1/2} + dt/2 a_{t-1}
            self.launch(extrapolate_velocity, n, [s.v_half, s.accel_prev, s.dt, s.u])
        fields = {"x": s.x, "u": s.u, "rho": s.rho, "pressure": s.pressure, "ids": s.ids}
        fields.update({f"vorticity_{name}": arr for name, arr in self.turbulence.output_arrays().items()})
        claim = self.snapshot_staging.copy(fields, n, timing=timing)
        m = self.model
        field_data = {"scene": self.scene.name, "solver": self.method, "spacing": m.spacing, "support_radius": m.support,
                      "particle_mass": m.mass, "dt": dt, "wall_net": self.frame_wall_net, "point_field_units": POINT_FIELD_UNITS}
        if self.sources.active:
            field_data.update({"emitted": self.sources.emitted, "removed": self.sources.removed, "capacity": s.capacity})
        index, wanted = self.frame_index, self.scene.output.fields

        def assemble() -> Frame:
            host = dict(claim.wait())
            x, u, ids = host.pop("x"), host.pop("u"), host.pop("ids")
            if not (np.isfinite(x).all() and np.isfinite(u).all()):
                raise SimulationError(nonfinite_frame_message(x, u, ids, step, t, cfl))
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
        return Frame(index=self.frame_index, time=self.time, step=self.step_count, positions=ik.centers_numpy(), point_data=point_data, field_data=field_data)

    def reset_stats(self) -> StepStats:
        """The counters since the last call, and fresh ones."""
        old, self.stats = self.stats, StepStats()
        self.pressure.stats = self.stats
        return old

    # ------------------------------------------------------------------ the public API benchmarks and analyses use

    @property
    def particle_count(self) -> int:
        """Fluid particles now."""
        return self.state.count

    @property
    def capacity(self) -> int:
        """Particle slots allocated (emitters fill them)."""
        return self.state.capacity

    @property
    def boundary_count(self) -> int:
        """Boundary (wall and obstacle) particles."""
        return self.boundary.count

    def neighbor_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """Per fluid particle, the lengths of its current fluid list (itself included) and boundary list (host copies)."""
        n = self.state.count
        fluid = self.fluid_nb.lists.count.numpy()[:n]
        boundary = self.boundary.lists.count.numpy()[:n] if self.boundary.present else np.zeros(n, dtype=np.int32)
        return fluid, boundary

    @property
    def boundary_x(self) -> np.ndarray:
        """Boundary particle positions (host, float64)."""
        return self.boundary.points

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
        """Let :meth:`run_steps` step freely: no frame-time clamp, and this frame's instant kernels in place (a step a
        frame left half done is finished first, against the frame end it was begun for)."""
        if self.mid_step:
            self._finish_step()
        self.state.frame_end.assign(np.array([1.0e30], dtype=np.float64))
        self.turbulence.start_frame(self.frame_index)

    def estimated_device_bytes(self) -> int:
        """Device memory this run's arrays take (the pre-check's estimate, summed over the components)."""
        return estimated_bytes(self.scene, self.model, self.capacity, self.boundary_count, cpu=not self.device.is_cuda)

    def obstacle_meshes(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, points, triangles) surfaces of the obstacles, for output beside the series."""
        return self.boundary.obstacle_meshes()

    def state_dict(self) -> dict[str, np.ndarray]:
        """The run's state as named host arrays (solver/checkpoint.py)."""
        from .checkpoint import simulation_state_dict

        return simulation_state_dict(self)

    def load_state_dict(self, data) -> None:
        """Restore :meth:`state_dict` data (ValueError with a one-line message when it does not fit)."""
        from .checkpoint import load_simulation_state

        load_simulation_state(self, data)
        self.reset_stats()
