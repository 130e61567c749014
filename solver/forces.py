"""Accelerations: pressure gradient, viscosity, gravity, and their boundary counterparts.

Pressure (symmetric SPH gradient, Monaghan 2005):
    a_i^p = -(1/M) [m sum_j (p_i/rho_i^2 + p_j/rho_j^2) grad W_ij + sum_b psi_b (p_i + p_b)/rho_i^2 grad W_ib]
with M the rest lattice's gradient moment (0.950 Wendland C2, 1.020 cubic spline at H = 2d; solver/model.py), in every
pressure solver: the pressure gradient is exact for a linear pressure on the rest lattice, so still water's pressure is
hydrostatic
with the wall pressure p_b = 0 (``boundary.pressure = "akinci"``: Akinci et al. 2012, the energy-consistent
term of the density summation, as in SPlisHSPlasH) or extrapolated from the fluid (``"adami"``: Adami et
al. 2012, :func:`~solver.boundary` ``wall_pressure``).

Where pressure is negative (periodic flows without pressure clamping), the
artificial pressure of Monaghan (2000) counters the tensile instability:
    a_i -= m sum_j R_ij (W_ij / W(d))^4 grad W_ij,  R_ij = eps (|p_i|/rho_i^2 [p_i<0] + |p_j|/rho_j^2 [p_j<0])

Viscosity (the laminar SPH viscosity of Morris, Fox & Zhu 1997, Eq. 8 there, for a constant kinematic nu):
    a_i^v = nu sum_j m (rho_i + rho_j)/(rho_i rho_j) (x_ij . grad W_ij) / (|x_ij|^2 + 0.01 H^2) u_ij
which is nu lap(u) to second order with the same lattice weight in every direction (Monaghan's
2(d+2) nu (u_ij . x_ij) form gives 0.70 nu in shear and 1.19 nu in compression on the H = 2d lattice); nu is divided
by the rest lattice's shear moment of this sum (0.922 Wendland C2, 0.992 cubic spline: SphParams.viscosity), so a shear
flow on the lattice feels the scene's nu;
for wall friction nu_w, the same sum over boundary particles b with mass psi_b, rho_b = rho_i and their
velocity u_b (0, or extrapolated for no slip: solver/boundary.py ``wall_velocity``).
"""

import functools

import warp as wp

from .kernels import sph_grad_w, sph_w
from .model import SphParams
from .neighbors import NeighborList, SlotGradients, pair_vector
from .passes import range_safe

TERM_PRESSURE = wp.constant(1)
TERM_VISCOSITY = wp.constant(2)
TERM_GRAVITY = wp.constant(4)


@wp.func
def viscosity_pair(ui: wp.vec3, uj: wp.vec3, rhoi: float, rhoj: float, d: wp.vec3, g: wp.vec3, eps: float, p: SphParams) -> wp.vec3:
    """Fluid neighbour j's share of a_i^v (Morris et al. 1997, above); eps = 0.01 H^2."""
    return (p.viscosity * p.mass * (rhoi + rhoj) / (rhoi * rhoj) * wp.dot(d, g) / (wp.dot(d, d) + eps)) * (ui - uj)


@wp.func
def wall_viscosity_pair(uib: wp.vec3, rhoi: float, psi_b: float, d: wp.vec3, g: wp.vec3, eps: float, p: SphParams) -> wp.vec3:
    """Boundary particle b's share of the wall friction (Morris's pair with mass psi_b and rho_b = rho_i); uib = u_i - u_b."""
    return (2.0 * p.boundary_viscosity * psi_b / rhoi * wp.dot(d, g) / (wp.dot(d, d) + eps)) * uib


@functools.lru_cache(maxsize=None)
def accelerations_kernel(wall_pressure: bool, cached: bool = False) -> wp.Kernel:
    """The force pass's kernel; ``wall_pressure``: the wall term carries p_b (``boundary.pressure = "adami"``), else Akinci's
    p_i alone; ``cached``: the pair gradients read from the step's :class:`SlotGradients` (DFSPH) instead of evaluated."""

    def compute_accelerations(
        x: wp.array(dtype=wp.vec3),
        u: wp.array(dtype=wp.vec3),
        rho: wp.array(dtype=float),
        pressure: wp.array(dtype=float),
        fluid: NeighborList,
        bx: wp.array(dtype=wp.vec3),
        bpsi: wp.array(dtype=float),
        bpressure: wp.array(dtype=float),
        bvelocity: wp.array(dtype=wp.vec3),
        bnd: NeighborList,
        gradients: SlotGradients,
        p: SphParams,
        terms: int,
        accel: wp.array(dtype=wp.vec3),
    ):
        """a_i = the sum of the terms selected by the bit mask (TERM_PRESSURE | TERM_VISCOSITY | TERM_GRAVITY)."""
        i = wp.tid()
        include_pressure = terms & TERM_PRESSURE
        include_viscosity = terms & TERM_VISCOSITY
        xi = x[i]
        ui = u[i]
        rhoi = rho[i]
        pi_term = float(0.0)
        if include_pressure != 0:
            pi_term = pressure[i] / (rhoi * rhoi)
        ri = p.tensile_coeff * wp.max(-pi_term, 0.0)
        eps = 0.01 * p.support * p.support
        a = wp.vec3(0.0)
        if (terms & TERM_GRAVITY) != 0:
            a = p.gravity
        k = int(0)
        k_end = fluid.count[i]
        while k < k_end:  # not range(): Warp's CPU code for a run-time range is slower (solver/cell_grid.py)
            j = fluid.index[i, k]
            if j != i:
                d = pair_vector(xi, x[j], p)
                g = wp.vec3(0.0)
                if wp.static(cached):
                    g = gradients.fluid[i, k]
                else:
                    g = sph_grad_w(d, p.support, p.kernel)
                if include_pressure != 0:
                    rhoj = rho[j]
                    pj_term = pressure[j] / (rhoj * rhoj)
                    a -= p.mass * ((pi_term + pj_term) * p.gradient_scale) * g
                    rij = ri + p.tensile_coeff * wp.max(-pj_term, 0.0)
                    if rij > 0.0:
                        fw = sph_w(wp.length(d), p.support, p.kernel) / p.tensile_w_ref
                        a -= p.mass * rij * (fw * fw * fw * fw) * g
                if include_viscosity != 0 and p.viscosity > 0.0:
                    a += viscosity_pair(ui, u[j], rhoi, rho[j], d, g, eps, p)
            k += 1
        k = int(0)
        k_end = bnd.count[i]
        while k < k_end:
            b = bnd.index[i, k]
            d = pair_vector(xi, bx[b], p)
            g = wp.vec3(0.0)
            if wp.static(cached):
                g = gradients.boundary[i, k]
            else:
                g = sph_grad_w(d, p.support, p.kernel)
            if include_pressure != 0:
                wall_term = pi_term  # Akinci: the fluid particle's own p_i
                if wp.static(wall_pressure):
                    wall_term = pi_term + bpressure[b] / (rhoi * rhoi)
                a -= bpsi[b] * (wall_term * p.gradient_scale) * g
            if include_viscosity != 0 and p.boundary_viscosity > 0.0:
                a += wall_viscosity_pair(ui - bvelocity[b], rhoi, bpsi[b], d, g, eps, p)
            k += 1
        accel[i] = a

    return range_safe(wp.kernel(compute_accelerations, module="unique"))



@functools.lru_cache(maxsize=None)
def pressure_accelerations_kernel(wall_pressure: bool) -> wp.Kernel:
    """The pressure part of the force pass alone (PCISPH's inner loop), with or without the wall's p_b."""

    def pressure_accelerations(
        x: wp.array(dtype=wp.vec3),
        rho: wp.array(dtype=float),
        pressure: wp.array(dtype=float),
        fluid: NeighborList,
        bx: wp.array(dtype=wp.vec3),
        bpsi: wp.array(dtype=float),
        bpressure: wp.array(dtype=float),
        bnd: NeighborList,
        p: SphParams,
        accel_p: wp.array(dtype=wp.vec3),
    ):
        """The pressure part of :func:`compute_accelerations` alone (PCISPH's inner loop)."""
        i = wp.tid()
        xi = x[i]
        rhoi = rho[i]
        pi_term = pressure[i] / (rhoi * rhoi)
        a = wp.vec3(0.0)
        k = int(0)
        k_end = fluid.count[i]
        while k < k_end:
            j = fluid.index[i, k]
            if j != i:
                rhoj = rho[j]
                a -= (p.mass * (pi_term + pressure[j] / (rhoj * rhoj)) * p.gradient_scale) * sph_grad_w(pair_vector(xi, x[j], p), p.support, p.kernel)
            k += 1
        k = int(0)
        k_end = bnd.count[i]
        while k < k_end:
            b = bnd.index[i, k]
            wall_term = pi_term  # Akinci: the fluid particle's own p_i
            if wp.static(wall_pressure):
                wall_term = pi_term + bpressure[b] / (rhoi * rhoi)
            a -= bpsi[b] * (wall_term * p.gradient_scale) * sph_grad_w(pair_vector(xi, bx[b], p), p.support, p.kernel)
            k += 1
        accel_p[i] = a

    return range_safe(wp.kernel(pressure_accelerations, module="unique"))


@range_safe
@wp.kernel
def add_external_force(accel: wp.array(dtype=wp.vec3), external: wp.array(dtype=wp.vec3)):
    """accel_i += f_ext_i of the previous step, then f_ext_i = 0 (``turbulence.external_force = "before_solve"``)."""
    i = wp.tid()
    accel[i] = accel[i] + external[i]
    external[i] = wp.vec3(0.0)
