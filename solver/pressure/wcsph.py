"""WCSPH: the Tait equation of state (Becker & Teschner 2007, Eq. 6 there), on the continuity density with delta-SPH
diffusion (default; Fourtakas et al. 2019) or on the density summation."""

import numpy as np
import warp as wp

from ..neighbors import slot_gradients
from ..passes import range_safe


@wp.struct
class TaitParams:
    stiffness: float  # B = rho0 c^2 / gamma [Pa]
    exponent: float  # gamma
    rest_density: float
    background_pressure: float  # [Pa]
    clamp_negative: int  # 1: p = max(p, 0)


@range_safe
@wp.kernel
def tait_pressure(rho: wp.array(dtype=float), tp: TaitParams, pressure: wp.array(dtype=float)):
    """p = B ((rho / rho0)^gamma - 1) + p_background."""
    i = wp.tid()
    pr = tp.stiffness * (wp.pow(rho[i] / tp.rest_density, tp.exponent) - 1.0)
    if tp.clamp_negative != 0:
        pr = wp.max(pr, 0.0)
    pressure[i] = pr + tp.background_pressure


def tait_stiffness(rest_density: float, speed_of_sound: float, exponent: float) -> float:
    """B = rho0 c^2 / gamma [Pa] (float64)."""
    return rest_density * speed_of_sound**2 / exponent


def tait_params(*, rest_density: float, speed_of_sound: float, exponent: float, background_pressure: float, clamp_negative: bool) -> TaitParams:
    tp = TaitParams()
    tp.stiffness = tait_stiffness(rest_density, speed_of_sound, exponent)
    tp.exponent = exponent
    tp.rest_density = rest_density
    tp.background_pressure = background_pressure
    tp.clamp_negative = 1 if clamp_negative else 0
    return tp


class WCSPHSolver:
    """Weakly compressible SPH: the Tait equation, then one force pass (pressure + viscosity + gravity).

    A pass provider: :meth:`passes` returns the step's pressure and force passes; with
    ``solver.wcsph.density = "continuity"`` the density is carried (:attr:`sums_density` is False) and
    :meth:`before_drift_passes` integrates it, with the density rate as its one per-particle scratch.
    """

    name = "wcsph"
    surface_offset = None  # no surface-carried density (solver/density.py): the continuity density keeps the surface's pressure

    def __init__(self, scene, model, *, state, params, fluid, boundary, reducer, launch, stats, viscosity_in_forces: bool, external=None):
        self.viscosity_in_forces = viscosity_in_forces  # the force pass carries the viscosity (and the wall velocity it needs)
        self.external = external  # the previous step's f_ext, added to a_t (turbulence.external_force = "before_solve")
        from ..forces import TERM_GRAVITY, TERM_PRESSURE, TERM_VISCOSITY, accelerations_kernel

        ws = scene.solver.wcsph
        self.sound_speed = self.speed_of_sound(scene)
        self.tait = tait_params(rest_density=model.rest_density, speed_of_sound=self.sound_speed, exponent=ws.exponent,
                                background_pressure=ws.background_pressure, clamp_negative=ws.clamp_negative_pressure)
        self.state, self.params, self.fluid, self.boundary = state, params, fluid, boundary
        self.reducer, self.launch, self.stats = reducer, launch, stats
        self.terms = int(TERM_PRESSURE) | (int(TERM_VISCOSITY) if viscosity_in_forces else 0) | int(TERM_GRAVITY)
        self.forces_kernel = accelerations_kernel(boundary.extrapolates_pressure)
        self.sums_density = ws.density == "summation"  # else the continuity equation carries it
        self.continuity = None
        self.density_rate = None
        if not self.sums_density:
            from ..density import ContinuityParams

            self.continuity = cp = ContinuityParams()
            cp.diffusion = ws.diffusion * 0.5 * model.support * self.sound_speed  # delta h c0, h = H / 2
            cp.stiffness = self.tait.stiffness
            cp.inverse_exponent = 1.0 / ws.exponent
            cp.renormalise = 1 if ws.rate_gradient == "renormalised" else 0
            self.density_rate = wp.zeros(state.capacity, dtype=float, device=state.device)
        self.gravity = scene.gravity
        self.spacing = model.spacing

    @staticmethod
    def bytes_per_particle(scene, cpu: bool = False) -> int:
        return 4 if scene.solver.wcsph.density == "continuity" else 0  # the density rate

    @staticmethod
    def speed_of_sound(scene) -> float:
        """c [m/s]: ``solver.wcsph.speed_of_sound``, else 10x the largest expected speed."""
        from ..model import expected_max_speed

        return scene.solver.wcsph.speed_of_sound or 10.0 * expected_max_speed(scene)

    @staticmethod
    def initial_positions(scene, model, x):
        """The starting lattice, compressed along gravity to the hydrostatic Tait density with the continuity density
        (solver/initial_state.py ``hydrostatic_compression``); as given with the summation."""
        from ..initial_state import hydrostatic_compression

        ws = scene.solver.wcsph
        if ws.density != "continuity":
            return x
        stiffness = tait_stiffness(model.rest_density, WCSPHSolver.speed_of_sound(scene), ws.exponent)
        return hydrostatic_compression(x, scene.gravity, model.spacing, model.rest_density, stiffness, ws.exponent)

    def carried_arrays(self) -> dict:
        """Per-particle state this solver carries between steps: none (it starts every solve from zero)."""
        return {}

    def density_passes(self, device_loops: bool = False) -> list:
        """Nothing between the densities and u_t."""
        return []

    def passes(self, device_loops: bool = False) -> list:
        """Tait pressure, then a_t (its max |a| feeds the next step's dt)."""
        return [("pressure (Tait)", self.equation_of_state), ("forces", self.forces)]

    def before_drift_passes(self, device_loops: bool = False) -> list:
        """The continuity equation's density update, from x_t and the drift's u_{t+1/2} (nothing with summation)."""
        return [] if self.sums_density else [("density (continuity)", self.integrate_density)]

    def initial_pressure(self) -> None:
        """The pressure of the initial densities (frame 0 carries real fields); with the continuity density the
        start is hydrostatic: rho from the Tait equation of rho0 |g| depth (solver/initial_state.py)."""
        if not self.sums_density:
            from ..initial_state import hydrostatic_density

            s, n = self.state, self.state.count
            rho = hydrostatic_density(s.x.numpy()[:n].astype(np.float64), self.gravity, self.spacing, self.tait.rest_density,
                                      self.tait.stiffness, self.tait.exponent)
            full = np.full(s.capacity, self.tait.rest_density, dtype=np.float32)
            full[:n] = rho
            s.rho.assign(full)
        self.equation_of_state()

    def integrate_density(self) -> None:
        from ..density import continuity_density_rate, integrate_density

        s, b = self.state, self.boundary
        self.launch(continuity_density_rate, s.count,
                    [s.x, s.v_half, s.rho, self.fluid.lists, b.x, b.psi, b.lists, self.params, self.continuity, self.density_rate])
        floor = self.tait.rest_density if self.tait.clamp_negative != 0 else 0.0
        self.launch(integrate_density, s.count, [self.density_rate, s.dt, floor, s.rho])

    def equation_of_state(self) -> None:
        s = self.state
        self.launch(tait_pressure, s.count, [s.rho, self.tait, s.pressure])
        self.boundary.update_pressure(self.launch, s.x, s.rho, s.pressure, self.params, self.tait.clamp_negative != 0)

    def forces(self) -> None:
        from ..forces import add_external_force

        s, b = self.state, self.boundary
        if self.viscosity_in_forces:
            b.update_velocity(self.launch, s.x, s.u, self.params)
        self.launch(self.forces_kernel, s.count,
                    [s.x, s.u, s.rho, s.pressure, self.fluid.lists, b.x, b.psi, b.pressure, b.velocity, b.lists, slot_gradients(), self.params, self.terms, s.accel])
        if self.external is not None:
            self.launch(add_external_force, s.count, [s.accel, self.external])
        self.reducer.max_length(s.accel, s.count, s.max_accel)

    def read_device_totals(self, frame_end: bool) -> None:
        """Nothing iterates on the device."""

    def enable_device_loop(self) -> None:
        """Nothing iterates on the device."""
