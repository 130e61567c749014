"""PCISPH (Solenthaler & Pajarola 2009): predict positions, correct pressure, until compression < eta.

Per iteration (Algorithm 1 of that paper):
    x*_i = x_i + dt (u_i^{t-1/2} + dt (a_i^np + a_i^p))
    rho*_i = density at x*           (fluid and boundary neighbours of this step)
    p_i += delta (rho*_i - rho0),    delta = rho0^2 / (2 m^2 dt^2 sum |grad W|^2)   (Eq. 8 there)
    a_i^p = pressure gradient of p with rho*  (Eq. 5 there), at the step's positions x_i
The solve stops after ``min_iterations`` once the mean compression
sum_i max(rho*_i - rho0, 0) / (n rho0) is below ``max_density_error``.
"""

import warp as wp

from ..density import density_at
from ..model import SphParams
from ..neighbors import NeighborList, SlotGradientCache, slot_gradients
from ..passes import range_safe


@range_safe
@wp.kernel
def predict_positions(
    x: wp.array(dtype=wp.vec3),
    v_half: wp.array(dtype=wp.vec3),
    accel_np: wp.array(dtype=wp.vec3),
    accel_p: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
    x_pred: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    h = dt[0]
    x_pred[i] = x[i] + h * (v_half[i] + h * (accel_np[i] + accel_p[i]))


@range_safe
@wp.kernel
def correct_pressure(
    x_pred: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
    delta_dt2: float,
    dt: wp.array(dtype=float),
    clamp_negative: int,
    use_offset: int,
    offset: wp.array(dtype=float),
    rho_pred: wp.array(dtype=float),
    pressure: wp.array(dtype=float),
):
    """rho*, then p += delta (rho* - rho0); with ``use_offset`` rho* carries the step's surface offset o_i
    (``solver.pcisph.density = "surface_carried"``, solver/density.py ``compute_density_surface_carried``).

    The convergence measure over rho* is a separate reduction (solver/reductions.py
    ``compression_stats``): one atomic per particle here serialised on one address.
    """
    i = wp.tid()
    rho = density_at(i, x_pred[i], x_pred, fluid, bx, bpsi, bnd, p)
    if use_offset != 0:
        rho += offset[i]
    rho_pred[i] = wp.max(rho, 0.5 * p.rest_density)
    err = rho - p.rest_density
    h = dt[0]
    pr = pressure[i] + (delta_dt2 / (h * h)) * err
    if clamp_negative != 0:
        pr = wp.max(pr, 0.0)
    pressure[i] = pr


@range_safe
@wp.kernel
def add_arrays(a: wp.array(dtype=wp.vec3), b: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = a[i] + b[i]


@wp.kernel
def pcisph_loop_start(iteration: wp.array(dtype=wp.int32), keep_iterating: wp.array(dtype=wp.int32)):
    """Before the PCISPH iterations of a step (device-side loop of the CUDA-graph path)."""
    iteration[0] = 0
    keep_iterating[0] = 1


@wp.kernel
def pcisph_loop_continue(
    error_stats: wp.array(dtype=float),
    n: int,
    min_iterations: int,
    max_iterations: int,
    max_mean_error: float,
    max_peak_error: float,
    iteration: wp.array(dtype=wp.int32),
    totals: wp.array(dtype=float),
    keep_iterating: wp.array(dtype=wp.int32),
):
    """After one PCISPH iteration: the host loop's convergence test, on the device.

    Stops after ``max_iterations``, or from ``min_iterations`` on once the mean compression is below
    ``max_mean_error`` and the peak below ``max_peak_error``. ``totals`` accumulates
    [iterations, largest final mean error, last iterations, last mean error, last peak error].
    """
    it = iteration[0] + 1
    iteration[0] = it
    mean = error_stats[0] / float(wp.max(n, 1))
    peak = error_stats[1]
    go = 1
    if it >= max_iterations:
        go = 0
    if it >= min_iterations and mean < max_mean_error and peak < max_peak_error:
        go = 0
    totals[0] = totals[0] + 1.0
    if go == 0:
        totals[1] = wp.max(totals[1], mean)
        totals[2] = float(it)
        totals[3] = mean
        totals[4] = peak
    keep_iterating[0] = go


class PCISPHSolver:
    """Predictive-corrective incompressible SPH (Solenthaler & Pajarola 2009) as a pass provider.

    Owns its scratch (x*, rho*, a_np, a_p and the error sums). Its pressure pass iterates on the host
    (reading the error after each iteration) or, on the graph path, in a device-side loop
    (``wp.capture_while``) whose counters :meth:`read_device_totals` reads back once per frame.
    """

    name = "pcisph"
    sums_density = True  # the step's density pass sums rho every step
    sound_speed = 0.0

    def __init__(self, scene, model, *, state, params, fluid, boundary, reducer, launch, stats, viscosity_in_forces: bool, external=None):
        from ..forces import TERM_GRAVITY, TERM_VISCOSITY, accelerations_kernel, pressure_accelerations_kernel

        self.viscosity_in_forces = viscosity_in_forces  # the force pass carries the viscosity (and the wall velocity it needs)
        self.external = external  # the previous step's f_ext, added to a_np (turbulence.external_force = "before_solve")
        n, dev = state.capacity, state.device
        self.cfg = scene.solver.pcisph
        self.model = model
        self.state, self.params, self.fluid, self.boundary = state, params, fluid, boundary
        self.reducer, self.launch, self.stats = reducer, launch, stats
        self.terms_nonpressure = (int(TERM_VISCOSITY) if viscosity_in_forces else 0) | int(TERM_GRAVITY)
        self.forces_kernel = accelerations_kernel(boundary.extrapolates_pressure)
        self.pressure_kernel = pressure_accelerations_kernel(boundary.extrapolates_pressure)
        self.x_pred = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.rho_pred = wp.zeros(n, dtype=float, device=dev)
        self.accel_np = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.accel_p = wp.zeros(n, dtype=wp.vec3, device=dev)
        self.error_stats = wp.zeros(2, dtype=float, device=dev)
        self.iteration = self.keep_iterating = self.totals = None
        self.last = (0, 0.0, 0.0)  # iterations, mean and peak compression of the last solve
        self.surface_offset = wp.zeros(n, dtype=float, device=dev) if scene.surface_carried_density else None
        self.gradients = None  # the density pass's grad W per slot, for the force pass and the method's walks, where kept
        if self.slot_gradients_kept(scene, cpu=not wp.get_device(dev).is_cuda):
            self.gradients = SlotGradientCache(n, fluid, boundary.search, dev)
            self.forces_kernel = accelerations_kernel(boundary.extrapolates_pressure, cached=True)

    @staticmethod
    def slot_gradients_kept(scene, cpu: bool) -> bool:
        """Whether the density pass keeps grad W per neighbour slot (as DFSPH's does) for the force pass and the method's
        walks: on the CPU where the method's scales run (their three walks read it; 6-9 % of DFSPH's method step there,
        docs/performance.md). Not on CUDA: at the full slot-major rows it would cost 2.3 kB a particle, and the gain is
        unmeasured there. The pressure iterations cannot use it (they move the positions)."""
        return cpu and bool(scene.turbulence.active_scales())

    @property
    def gradient_cache(self):
        """(grad W_ij per fluid slot, grad W_ib per boundary slot, the walls' sum of V_b grad W_ib) where kept, else None."""
        return self.gradients.arrays if self.gradients is not None else None

    @staticmethod
    def bytes_per_particle(scene, cpu: bool = False) -> int:
        """x*, rho*, a_np, a_p; the surface offset; where kept (``cpu``), the per-slot gradients and the walls' sum."""
        kept = SlotGradientCache.bytes_per_particle(scene.particles.support_factor) if PCISPHSolver.slot_gradients_kept(scene, cpu) else 0
        return 40 + (4 if scene.surface_carried_density else 0) + kept

    def carried_arrays(self) -> dict:
        """Per-particle state this solver carries between steps: the surface-carried density's offset where the scene
        asks for it (each solve starts from zero pressure)."""
        return {} if self.surface_offset is None else {"surface_offset": self.surface_offset}

    @staticmethod
    def initial_positions(scene, model, x):
        """The starting lattice as given (the density is summed from it)."""
        return x

    def before_drift_passes(self, device_loops: bool = False) -> list:
        """Nothing between the kick and the drift (the density is summed every step)."""
        return []

    def density_passes(self, device_loops: bool = False) -> list:
        """Nothing between the densities and u_t."""
        return []

    def passes(self, device_loops: bool = False) -> list:
        """Non-pressure forces, then the pressure iteration (host loop, or device loop on the graph path)."""
        solve = self.solve_device_loop if device_loops else self.solve
        return [("non-pressure forces", self.forces_nonpressure), ("pressure (PCISPH)", solve)]

    def initial_pressure(self) -> None:
        """PCISPH starts from zero pressure."""

    def enable_device_loop(self) -> None:
        """The device-side loop counters of the graph path."""
        dev = self.state.device
        self.iteration = wp.zeros(1, dtype=wp.int32, device=dev)
        self.keep_iterating = wp.zeros(1, dtype=wp.int32, device=dev)
        self.totals = wp.zeros(5, dtype=float, device=dev)

    def forces_nonpressure(self) -> None:
        from ..forces import add_external_force

        s, b = self.state, self.boundary
        if self.viscosity_in_forces:
            b.update_velocity(self.launch, s.x, s.u, self.params)
        self.launch(self.forces_kernel, s.count,
                    [s.x, s.u, s.rho, s.pressure, self.fluid.lists, b.x, b.psi, b.pressure, b.velocity, b.lists,
                     slot_gradients(self.gradient_cache), self.params, self.terms_nonpressure, self.accel_np])
        if self.external is not None:
            self.launch(add_external_force, s.count, [self.accel_np, self.external])
        self.reducer.max_length(self.accel_np, s.count, s.max_accel)

    def predict_correct(self) -> None:
        """One iteration's launches: predict x*, rho*, correct p (error into ``error_stats``), a_p."""
        s, n, b = self.state, self.state.count, self.boundary
        clamp = 1 if self.cfg.clamp_negative_pressure else 0
        self.error_stats.zero_()
        self.launch(predict_positions, n, [s.x, s.v_half, self.accel_np, self.accel_p, s.dt, self.x_pred])
        self.launch(correct_pressure, n,
                    [self.x_pred, self.fluid.lists, b.x, b.psi, b.lists, self.params, self.model.pcisph_delta_dt2, s.dt, clamp,
                     0 if self.surface_offset is None else 1, self.rho_pred if self.surface_offset is None else self.surface_offset,
                     self.rho_pred, s.pressure])
        self.reducer.compression_stats(self.rho_pred, n, self.model.rest_density, self.error_stats)
        b.update_pressure(self.launch, s.x, self.rho_pred, s.pressure, self.params, self.cfg.clamp_negative_pressure)
        self.launch(self.pressure_kernel, n, [s.x, self.rho_pred, s.pressure, self.fluid.lists, b.x, b.psi, b.pressure, b.lists, self.params, self.accel_p])

    def solve(self) -> None:
        """Iterate until the mean compression < max_density_error and the peak < max_peak_density_error (host test)."""
        s, n, cfg = self.state, self.state.count, self.cfg
        s.pressure.zero_()
        self.accel_p.zero_()
        iterations = 0
        mean_err = max_err = 0.0
        for it in range(cfg.max_iterations):
            self.predict_correct()
            iterations = it + 1
            if iterations >= cfg.min_iterations:
                es = self.error_stats.numpy()
                mean_err, max_err = float(es[0]) / max(n, 1), float(es[1])
                if mean_err < cfg.max_density_error and max_err < cfg.max_peak_density_error:
                    break
        self.launch(add_arrays, n, [self.accel_np, self.accel_p, s.accel])
        self.stats.pressure_iterations += iterations
        self.stats.max_density_error = max(self.stats.max_density_error, mean_err)
        self.last = (iterations, mean_err, max_err)

    def _device_iteration(self) -> None:
        cfg, n = self.cfg, self.state.count
        self.predict_correct()
        self.launch(pcisph_loop_continue, 1,
                    [self.error_stats, n, cfg.min_iterations, cfg.max_iterations, cfg.max_density_error, cfg.max_peak_density_error,
                     self.iteration, self.totals, self.keep_iterating])

    def solve_device_loop(self) -> None:
        """:meth:`solve` with the convergence test on the device (graph path)."""
        s, n = self.state, self.state.count
        s.pressure.zero_()
        self.accel_p.zero_()
        self.launch(pcisph_loop_start, 1, [self.iteration, self.keep_iterating])
        wp.capture_while(self.keep_iterating, self._device_iteration)
        self.launch(add_arrays, n, [self.accel_np, self.accel_p, s.accel])

    def read_device_totals(self, frame_end: bool) -> None:
        """Fold the device loop's counters into the host stats (once per frame or run_steps call)."""
        totals = self.totals.numpy()
        self.stats.pressure_iterations += int(round(float(totals[0])))
        if frame_end:
            self.stats.max_density_error = max(self.stats.max_density_error, float(totals[1]))
            self.last = (int(totals[2]), float(totals[3]), float(totals[4]))
        self.totals.zero_()
