"""DFSPH: Divergence-Free SPH (Bender & Koschier 2015, 2017) as a pass provider.

Two implicit solves per step, both Jacobi iterations on kappa_i = rho0 p_i / rho_i^2 (units m^2/s^2) in
the density-ratio form (volumes V_j = m / rho0, boundary volumes psi_b / rho0; rho_hat = rho / rho0):

    pressure acceleration   a_i = -(1/M) [sum_j V_j (kappa_i + kappa_j) grad W_ij + sum_b V_b (kappa_i + kappa_b) grad W_ib]
    density change rate     D_i = sum_j V_j (v_i - v_j) . grad W_ij + sum_b V_b v_i . grad W_ib
    factor (Eq. 11, 2017)   alpha_i = M / (sum_j |V_j grad W_ij|^2 + |sum_j V_j grad W_ij + sum_b V_b grad W_ib|^2)

with M the rest lattice's gradient moment (solver/model.py; 0.950 for Wendland C2 at H = 2d), as in WCSPH's and
PCISPH's pressure force: the pressure gradient is then exact for a linear pressure on the rest lattice, so the
pressure of still water is hydrostatic (alpha carries M so the Jacobi step sees the acceleration it applies).

The wall's kappa_b = rho0 p_b / rho_i^2 is 0 with Akinci's term (``boundary.pressure = "akinci"``); with Adami's
(``"adami"``, the default) the density solve's p_b is extrapolated from the fluid's p = kappa rho^2 / rho0 with the
hydrostatic term (solver/boundary.py ``wall_pressure``) in every iteration. On walls that continue the fluid's rest
lattice, sum_j V_j grad W_ij + sum_b V_b grad W_ib = 0 for the particles next to them: Akinci's term alone cannot push
them off the wall, and the density solve's answer is pressure in every other layer, the layers between falling (the
still tank moved at 134 mm/s, its pressure 19 % off). The divergence solve keeps Akinci's term (no hydrostatic part
belongs in a velocity correction).

- the divergence-free solve (Algorithm 2), right after the neighbours and densities of the step: drives
  D_i to zero (only compression counts; particles with fewer than 20 neighbours are left alone), then
  u_{t-1/2} += dt a^v (the velocity the step starts from is divergence-free at the new positions);
- the constant-density solve (Algorithm 3), after the non-pressure forces: with v* = u_{t-1/2} + dt a_np
  and rho_adv = rho_hat + dt D(v*), drives rho_adv + dt^2 sum_j V_j (a_i - a_j) . grad W_ij to 1 (only
  compression counts), and a_t = a_np + a^p, so the kick, the Hermite correction and the method's
  forces see the full acceleration as with the other solvers.

Each Jacobi step (as SPlisHSPlasH's TimeStepDFSPH): kappa_i = max(kappa_i - 0.5 (s_i - A_i) alpha_i / dt^k, 0)
(k = 2 density, 1 divergence), with s_i = 1 - rho_adv_i (density) or -D_i (divergence) and A_i the change the
current kappa causes: a relaxed projected Jacobi step, which lowers kappa where it overshot (the step
kappa_i -= min(s_i - A_i, 0) alpha_i / dt^k could only raise it). r_i = min(s_i - A_i, 0) is the error. The
solve stops from min_iterations on once the mean of -r is below the scene's tolerance (density: a
fraction of rho0; divergence: a fraction of rho0 per step). Warm start (2017, Section 3.3): each solve starts from
``solver.dfsph.warm_start`` times the previous step's kappa dt^k where the particle is compressed. It is 0 by default:
SPlisHSPlasH's 0.5 saves iterations, but in a tank 0.24 or 0.32 m wide the water column then breathes with a growing
amplitude and churns at 100-150 mm/s (docs/method.md).
The pressure written to the frames is p = kappa rho^2 / rho0 of the density solve.

The positions hold still from the density pass to the drift, so the density pass (solver/density.py
``compute_density_and_gradients``) stores grad W_ij and grad W_ib per neighbour slot (and the walls' sum of V_b grad W_ib)
once per step in the same walk; every later DFSPH walk reads them times V_j = m / rho0 or V_b = psi_b / rho0 (V_j is
divided in float32 as the device divides), and the force pass and the method's walks read them as they are
(``SlotGradients``, solver/neighbors.py) instead of evaluating the kernel gradient again (2 x 12 bytes per list slot; on
this project's CPU the cache made the DFSPH step 1.35-1.50x faster, the method's walks on it 6-9 %, docs/performance.md).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..model import SphParams
from ..neighbors import NeighborList, SlotGradientCache
from ..passes import range_safe
from .pcisph import PCISPHSolver, add_arrays, pcisph_loop_continue, pcisph_loop_start

MIN_NEIGHBORS_FOR_DIVERGENCE = wp.constant(20)  # particle deficiency (free surface, splashes): no divergence solve
WARM_START_CAP = wp.constant(0.00025)  # SPlisHSPlasH's cap on the warm-start kappa dt^2
JACOBI_RELAXATION = wp.constant(0.5)  # SPlisHSPlasH's relaxation of the Jacobi step


@wp.struct
class CachedPairs:
    """A particle's neighbour lists and the step's grad W in their slots (filled by the density pass), as every DFSPH
    walk after it reads them (times V_j = m / rho0, or V_b = psi_b / rho0)."""

    fluid: NeighborList
    bnd: NeighborList
    grad_fluid: wp.array2d(dtype=wp.vec3)  # grad W_ij per fluid slot (0 in the self slot)
    grad_boundary: wp.array2d(dtype=wp.vec3)  # grad W_ib per boundary slot
    grad_boundary_sum: wp.array(dtype=wp.vec3)  # sum_b V_b grad W_ib
    bpsi: wp.array(dtype=float)  # the boundary particles' psi_b (V_b = psi_b / rho0)
    volume: float  # V_j = m / rho0


@range_safe
@wp.kernel
def dfsph_factor(
    pairs: CachedPairs,
    p: SphParams,
    factor: wp.array(dtype=float),
):
    """alpha_i = M / (sum_j |V_j grad W_ij|^2 + |sum_j V_j grad W_ij + sum_b V_b grad W_ib|^2) (0 for a lone particle)."""
    i = wp.tid()
    grad_sum = pairs.grad_boundary_sum[i]
    sq_sum = float(0.0)
    k = int(0)
    k_end = pairs.fluid.count[i]
    while k < k_end:
        g = pairs.volume * pairs.grad_fluid[i, k]
        grad_sum += g
        sq_sum += wp.dot(g, g)
        k += 1
    s = (sq_sum + wp.dot(grad_sum, grad_sum)) * p.gradient_scale  # the pressure acceleration carries 1/M
    f = float(0.0)
    if s > 1.0e-9:
        f = 1.0 / s
    factor[i] = f


@wp.func
def density_rate(i: int, vi: wp.vec3, v: wp.array(dtype=wp.vec3), pairs: CachedPairs) -> float:
    """D_i = sum_j V_j (v_i - v_j) . grad W_ij + sum_b V_b v_i . grad W_ib (the walls are at rest), on the step's
    cached V grad W (the self slot holds 0)."""
    d = float(0.0)
    k = int(0)
    k_end = pairs.fluid.count[i]
    while k < k_end:
        d += wp.dot(vi - v[pairs.fluid.index[i, k]], pairs.volume * pairs.grad_fluid[i, k])
        k += 1
    return d + wp.dot(vi, pairs.grad_boundary_sum[i])


@range_safe
@wp.kernel
def divergence_source(
    v: wp.array(dtype=wp.vec3),
    pairs: CachedPairs,
    dt: wp.array(dtype=float),
    stored: wp.array(dtype=float),
    warm_start: float,
    rate: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
):
    """rate_i = max(D_i, 0) (0 where the particle has too few neighbours); kappa^v warm-started from ``warm_start`` times
    ``stored`` (kappa dt)."""
    i = wp.tid()
    d = wp.max(density_rate(i, v[i], v, pairs), 0.0)
    if pairs.fluid.count[i] + pairs.bnd.count[i] < MIN_NEIGHBORS_FOR_DIVERGENCE:
        d = 0.0
    rate[i] = d
    kv = float(0.0)
    if d > 0.0:
        kv = warm_start * stored[i] / dt[0]
    kappa[i] = kv


@range_safe
@wp.kernel
def density_source(
    rho: wp.array(dtype=float),
    pairs: CachedPairs,
    p: SphParams,
    dt: wp.array(dtype=float),
    stored: wp.array(dtype=float),
    v_star: wp.array(dtype=wp.vec3),
    warm_start: float,
    rho_adv: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
):
    """rho_adv = rho_hat + dt D(v*) with v* = u_{t-1/2} + dt a_np (:func:`predict_velocity`); kappa warm-started from
    ``warm_start`` times the stored kappa dt^2."""
    i = wp.tid()
    h = dt[0]
    adv = rho[i] / p.rest_density + h * density_rate(i, v_star[i], v_star, pairs)
    rho_adv[i] = adv
    k = float(0.0)
    if adv > 1.0:
        k = warm_start * wp.min(stored[i], WARM_START_CAP) / (h * h)
    kappa[i] = k


@range_safe
@wp.kernel
def predict_velocity(v_half: wp.array(dtype=wp.vec3), accel_np: wp.array(dtype=wp.vec3), dt: wp.array(dtype=float), v_star: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    v_star[i] = v_half[i] + dt[0] * accel_np[i]


@range_safe
@wp.kernel
def kappa_acceleration(
    kappa: wp.array(dtype=float),
    pairs: CachedPairs,
    p: SphParams,
    rho: wp.array(dtype=float),
    bpressure: wp.array(dtype=float),
    wall_pressure: int,
    accel: wp.array(dtype=wp.vec3),
):
    """a_i = -(1/M) [sum_j V_j (kappa_i + kappa_j) grad W_ij + sum_b V_b (kappa_i + kappa_b) grad W_ib], kappa_b = rho0 p_b / rho_i^2
    where ``wall_pressure`` (else 0: Akinci's term)."""
    i = wp.tid()
    ki = kappa[i]
    wall_scale = float(0.0)
    if wall_pressure != 0:
        wall_scale = p.rest_density / (rho[i] * rho[i])
    a = wp.vec3(0.0)
    k = int(0)
    k_end = pairs.fluid.count[i]
    while k < k_end:  # the self slot's cached gradient is 0
        a -= (ki + kappa[pairs.fluid.index[i, k]]) * (pairs.volume * pairs.grad_fluid[i, k])
        k += 1
    a -= ki * pairs.grad_boundary_sum[i]
    if wall_pressure != 0:
        k = int(0)
        k_end = pairs.bnd.count[i]
        while k < k_end:
            b = pairs.bnd.index[i, k]
            a -= (wall_scale * bpressure[b]) * ((pairs.bpsi[b] / p.rest_density) * pairs.grad_boundary[i, k])
            k += 1
    accel[i] = p.gradient_scale * a


@range_safe
@wp.kernel
def jacobi_update(
    accel: wp.array(dtype=wp.vec3),
    pairs: CachedPairs,
    source: wp.array(dtype=float),
    density_solve: int,
    factor: wp.array(dtype=float),
    dt: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
    semi_iteration: int,
    chebyshev: wp.array(dtype=float),
    kappa_before: wp.array(dtype=float),
    residual: wp.array(dtype=float),
):
    """One Jacobi step, kappa = max(kappa - 0.5 (s - A) alpha / scale, 0). density_solve: s = 1 - rho_adv, A = dt^2 div(a),
    scale = dt^2; else s = -rate, A = dt div(a), scale = dt. With ``semi_iteration`` the step is combined with the
    iterate before (``kappa_before``) by the weight omega = ``chebyshev[0]`` of :func:`chebyshev_weight` (Wang 2015).

    ``residual`` receives 1 + |r| (|r| dt for the divergence solve: a density fraction per step, as the
    tolerance), so the reduction's sum of its excess over 1 (solver/reductions.py) is the error sum."""
    i = wp.tid()
    h = dt[0]
    scale = h
    s = -source[i]
    if density_solve != 0:
        scale = h * h
        s = 1.0 - source[i]
    change = scale * density_rate(i, accel[i], accel, pairs)
    full = s - change
    if density_solve == 0:
        if pairs.fluid.count[i] + pairs.bnd.count[i] < MIN_NEIGHBORS_FOR_DIVERGENCE:
            full = 0.0
    r = wp.min(full, 0.0)
    now = kappa[i]
    jacobi = wp.max(now - JACOBI_RELAXATION * full * factor[i] / scale, 0.0)
    if semi_iteration != 0:  # Wang (2015): kappa^{k+1} = max(omega (jacobi - kappa^{k-1}) + kappa^{k-1}, 0)
        before = kappa_before[i]
        kappa_before[i] = now
        omega = chebyshev[0]
        if omega != 1.0:
            jacobi = wp.max(omega * (jacobi - before) + before, 0.0)
    kappa[i] = jacobi
    per_step = -r
    if density_solve == 0:
        per_step = -r * h
    residual[i] = 1.0 + per_step


CHEBYSHEV_DELAY = wp.constant(2)  # plain Jacobi steps before the semi-iteration starts (Wang 2015's S)


@wp.kernel
def chebyshev_weight(rho: float, state: wp.array(dtype=float)):
    """Before each Jacobi step: state = [omega, iterations so far]; omega = 1 for the first CHEBYSHEV_DELAY steps, then
    2 / (2 - rho^2), then 4 / (4 - rho^2 omega) (Wang 2015, Eq. 12, the Chebyshev semi-iteration's weights)."""
    k = state[1] + 1.0
    w = float(1.0)
    if rho > 0.0:
        if k == float(CHEBYSHEV_DELAY + 1):
            w = 2.0 / (2.0 - rho * rho)
        elif k > float(CHEBYSHEV_DELAY + 1):
            w = 4.0 / (4.0 - rho * rho * state[0])
    state[0] = w
    state[1] = k


@range_safe
@wp.kernel
def add_velocity(v: wp.array(dtype=wp.vec3), accel: wp.array(dtype=wp.vec3), dt: wp.array(dtype=float)):
    i = wp.tid()
    v[i] = v[i] + dt[0] * accel[i]


@range_safe
@wp.kernel
def store_kappa(kappa: wp.array(dtype=float), dt: wp.array(dtype=float), power: int, stored: wp.array(dtype=float)):
    """kappa dt^power: the warm start of the next step, independent of the step size."""
    i = wp.tid()
    h = dt[0]
    s = kappa[i] * h
    if power == 2:
        s = s * h
    stored[i] = s


@range_safe
@wp.kernel
def kappa_to_pressure(kappa: wp.array(dtype=float), rho: wp.array(dtype=float), rest_density: float, pressure: wp.array(dtype=float)):
    """p = kappa rho^2 / rho0 (the frames' pressure field)."""
    i = wp.tid()
    pressure[i] = kappa[i] * rho[i] * rho[i] / rest_density


class DFSPHSolver:
    """Divergence-free SPH: the factor and divergence solve after the densities, the constant-density solve after
    the non-pressure forces. Owns its scratch; iterates on the host, or in device loops on the graph path."""

    name = "dfsph"
    sums_density = True  # the step's density pass sums rho every step
    sound_speed = 0.0

    def __init__(self, scene, model, *, state, params, fluid, boundary, reducer, launch, stats, viscosity_in_forces: bool, external=None):
        self.viscosity_in_forces = viscosity_in_forces  # the force pass carries the viscosity (and the wall velocity it needs)
        self.external = external  # the previous step's f_ext, added to a_np (turbulence.external_force = "before_solve")
        from ..forces import TERM_GRAVITY, TERM_VISCOSITY, accelerations_kernel

        n, dev = state.capacity, state.device
        self.cfg = scene.solver.dfsph
        self.model = model
        self.state, self.params, self.fluid, self.boundary = state, params, fluid, boundary
        self.reducer, self.launch, self.stats = reducer, launch, stats
        self.terms_nonpressure = (int(TERM_VISCOSITY) if viscosity_in_forces else 0) | int(TERM_GRAVITY)
        self.forces_kernel = accelerations_kernel(boundary.extrapolates_pressure, cached=True)  # PCISPH's non-pressure pass below, on the cache
        z1 = lambda: wp.zeros(n, dtype=float, device=dev)  # noqa: E731
        z3 = lambda: wp.zeros(n, dtype=wp.vec3, device=dev)  # noqa: E731
        self.factor, self.kappa, self.source, self.residual = z1(), z1(), z1(), z1()
        self.semi_iteration = 1 if self.cfg.chebyshev > 0.0 else 0
        self.chebyshev = wp.zeros(2, dtype=float, device=dev)  # [omega, iterations] of the current solve (chebyshev_weight)
        self.kappa_before = z1() if self.semi_iteration else self.kappa  # the iterate before (never read where off)
        self.stored_density, self.stored_divergence = z1(), z1()
        self.accel_np, self.accel_p, self.v_star = z3(), z3(), z3()
        self.error_stats = wp.zeros(2, dtype=float, device=dev)
        # the step's grad W per neighbour slot (filled by the density pass), in the lists' own shape and layout
        self.gradients = SlotGradientCache(n, fluid, boundary.search, dev)
        self.volume = float(np.float32(params.mass) / np.float32(params.rest_density))  # V_j, divided as the device divides
        self.loops = {}
        self.last = (0, 0.0, 0.0)  # density solve: iterations, mean and peak residual
        self.last_divergence = (0, 0.0)
        self.surface_offset = z1() if scene.surface_carried_density else None  # o_i of solver/density.py's surface-carried density

    @staticmethod
    def bytes_per_particle(scene, cpu: bool = False) -> int:
        """factor, kappa, source, residual, two warm starts (and the surface offset, and the Chebyshev semi-iteration's
        iterate before); a_np, a_p, v*; the cached grad W of both lists' slots and the walls' sum."""
        offset = 4 if scene.surface_carried_density else 0
        before = 4 if scene.solver.dfsph.chebyshev > 0.0 else 0
        return 6 * 4 + offset + before + 3 * 12 + SlotGradientCache.bytes_per_particle(scene.particles.support_factor)

    def carried_arrays(self) -> dict:
        """The warm starts (kappa dt^2, kappa^v dt) and the surface-carried density's offset: carried between steps,
        permuted with the particles, checkpointed."""
        out = {"stored_density": self.stored_density, "stored_divergence": self.stored_divergence}
        if self.surface_offset is not None:
            out["surface_offset"] = self.surface_offset
        return out

    @staticmethod
    def initial_positions(scene, model, x):
        """The starting lattice as given (the density is summed from it)."""
        return x

    def before_drift_passes(self, device_loops: bool = False) -> list:
        """Nothing between the kick and the drift (the density is summed every step)."""
        return []

    def density_passes(self, device_loops: bool = False) -> list:
        """The factor and, where the scene asks, the divergence-free solve (after the step's densities)."""
        out = [("DFSPH factor", self.compute_factor)]
        if self.cfg.divergence_solve:
            out.append(("divergence solve (DFSPH)", lambda: self.divergence_solve(device_loops)))
        return out

    def passes(self, device_loops: bool = False) -> list:
        return [("non-pressure forces", self.forces_nonpressure), ("pressure (DFSPH)", lambda: self.density_solve(device_loops))]

    def initial_pressure(self) -> None:
        """DFSPH starts from zero pressure."""

    def enable_device_loop(self) -> None:
        dev = self.state.device
        for name in ("density", "divergence"):
            self.loops[name] = (wp.zeros(1, dtype=wp.int32, device=dev), wp.zeros(1, dtype=wp.int32, device=dev), wp.zeros(5, dtype=float, device=dev))

    # ------------------------------------------------------------------ passes

    def _args(self):
        """The lists and the cached gradients as the walks read them (built per launch: the lists are the searches' own)."""
        pairs = CachedPairs()
        pairs.fluid, pairs.bnd = self.fluid.lists, self.boundary.lists
        pairs.grad_fluid, pairs.grad_boundary, pairs.grad_boundary_sum = self.gradients.arrays
        pairs.bpsi = self.boundary.psi
        pairs.volume = self.volume
        return [pairs]

    @property
    def gradient_cache(self) -> tuple:
        """(grad W_ij per fluid slot, grad W_ib per boundary slot, the walls' sum of V_b grad W_ib): the density pass fills
        them (solver/density.py ``compute_density_and_gradients``; Simulation._density); valid from there to the drift."""
        return self.gradients.arrays

    def compute_factor(self) -> None:
        """alpha from the step's cached V grad W (the density pass, at these positions, filled the cache)."""
        self.launch(dfsph_factor, self.state.count, [*self._args(), self.params, self.factor])

    forces_nonpressure = PCISPHSolver.forces_nonpressure  # a_np = g + viscosity, then max |a| (the same pass)

    def _pressure_acceleration(self, density_solve: int) -> None:
        """a_p of the current kappa; in the density solve with Adami's wall pressure, p_b from p = kappa rho^2 / rho0 first
        (``state.pressure`` is scratch until the solve writes the frames' field)."""
        s, n, b = self.state, self.state.count, self.boundary
        wall = 1 if density_solve and b.extrapolates_pressure else 0
        if wall:
            self.launch(kappa_to_pressure, n, [self.kappa, s.rho, self.model.rest_density, s.pressure])
            b.update_pressure(self.launch, s.x, s.rho, s.pressure, self.params, True)
        self.launch(kappa_acceleration, n, [self.kappa, *self._args(), self.params, s.rho, b.pressure, wall, self.accel_p])

    def _iteration(self, density_solve: int) -> None:
        s, n = self.state, self.state.count
        self._pressure_acceleration(density_solve)
        if self.semi_iteration:
            self.launch(chebyshev_weight, 1, [self.cfg.chebyshev, self.chebyshev])
        self.launch(jacobi_update, n, [self.accel_p, *self._args(), self.source, density_solve, self.factor, s.dt, self.kappa,
                                       self.semi_iteration, self.chebyshev, self.kappa_before, self.residual])
        self.error_stats.zero_()
        self.reducer.compression_stats(self.residual, n, 1.0, self.error_stats)

    def _solve(self, density_solve: int, tolerance: float, device_loops: bool) -> tuple:
        """Iterate; the host loop returns (iterations, mean residual, peak residual)."""
        n = self.state.count
        cfg = self.cfg
        min_it = cfg.min_iterations if density_solve else 1
        if self.semi_iteration:
            self.chebyshev.zero_()
        if device_loops:
            iteration, keep, totals = self.loops["density" if density_solve else "divergence"]

            def body():
                self._iteration(density_solve)
                self.launch(pcisph_loop_continue, 1, [self.error_stats, n, min_it, cfg.max_iterations, tolerance, 1.0e30, iteration, totals, keep])

            self.launch(pcisph_loop_start, 1, [iteration, keep])
            wp.capture_while(keep, body)
            return None
        iterations, mean, peak = 0, 0.0, 0.0
        for it in range(cfg.max_iterations):
            self._iteration(density_solve)
            iterations = it + 1
            es = self.error_stats.numpy()
            mean, peak = float(es[0]) / max(n, 1), float(es[1])
            if iterations >= min_it and mean < tolerance:  # as the device loop's test (pcisph_loop_continue)
                break
        return iterations, mean, peak

    def divergence_solve(self, device_loops: bool = False) -> None:
        """Algorithm 2: make the starting velocity divergence-free at the new positions; u_{t-1/2} += dt a^v."""
        s, n = self.state, self.state.count
        self.launch(divergence_source, n, [s.v_half, *self._args(), s.dt, self.stored_divergence, self.cfg.warm_start, self.source, self.kappa])
        result = self._solve(0, self.cfg.max_divergence_error, device_loops)
        self._pressure_acceleration(0)
        self.launch(add_velocity, n, [s.v_half, self.accel_p, s.dt])
        if self.cfg.warm_start > 0.0:  # the stored kappa only feeds the next step's warm start
            self.launch(store_kappa, n, [self.kappa, s.dt, 1, self.stored_divergence])
        if result is not None:
            self.last_divergence = result[:2]

    def density_solve(self, device_loops: bool = False) -> None:
        """Algorithm 3: kappa such that the predicted density is rho0 where compressed; a_t = a_np + a^p."""
        s, n = self.state, self.state.count
        self.launch(predict_velocity, n, [s.v_half, self.accel_np, s.dt, self.v_star])
        self.launch(density_source, n, [s.rho, *self._args(), self.params, s.dt, self.stored_density, self.v_star, self.cfg.warm_start, self.source,
                                        self.kappa])
        result = self._solve(1, self.cfg.max_density_error, device_loops)
        self._pressure_acceleration(1)
        self.launch(add_arrays, n, [self.accel_np, self.accel_p, s.accel])
        if self.cfg.warm_start > 0.0:
            self.launch(store_kappa, n, [self.kappa, s.dt, 2, self.stored_density])
        self.launch(kappa_to_pressure, n, [self.kappa, s.rho, self.model.rest_density, s.pressure])
        if result is not None:
            iterations, mean, peak = result
            self.stats.pressure_iterations += iterations
            self.stats.max_density_error = max(self.stats.max_density_error, mean)
            self.last = result

    def read_device_totals(self, frame_end: bool) -> None:
        """Fold the device loops' counters into the host stats."""
        totals = self.loops["density"][2].numpy()
        self.stats.pressure_iterations += int(round(float(totals[0])))
        if frame_end:
            self.stats.max_density_error = max(self.stats.max_density_error, float(totals[1]))
            self.last = (int(totals[2]), float(totals[3]), float(totals[4]))
        for _, _, t in self.loops.values():
            t.zero_()
