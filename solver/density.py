"""Density: the summation over fluid and boundary neighbours (Akinci et al. 2012, Eq. 4 there) and the continuity equation with density diffusion."""

import warp as wp

from .kernels import sph_grad_w, sph_w
from .model import SphParams
from .neighbors import NeighborList, pair_vector
from .passes import range_safe


@wp.func
def density_at(
    i: int,
    xi: wp.vec3,
    x: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
) -> float:
    """rho_i = m sum_j W(x_i - x_j) + sum_b psi_b W(x_i - x_b), at (possibly predicted) positions."""
    rho = float(0.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:  # not range(): Warp's CPU code for a run-time range is slower (solver/cell_grid.py)
        j = fluid.index[i, k]
        rho += p.mass * sph_w(wp.length(pair_vector(xi, x[j], p)), p.support, p.kernel)
        k += 1
    k = int(0)
    k_end = bnd.count[i]
    while k < k_end:
        b = bnd.index[i, k]
        rho += bpsi[b] * sph_w(wp.length(pair_vector(xi, bx[b], p)), p.support, p.kernel)
        k += 1
    return rho


@range_safe
@wp.kernel
def compute_density(
    x: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
    rho: wp.array(dtype=float),
):
    i = wp.tid()
    rho[i] = density_at(i, x[i], x, fluid, bx, bpsi, bnd, p)


SURFACE_FIRST_MOMENT = wp.constant(0.5)  # |sum V grad W| H above which a support counts as cut by a free surface
SPLASH_NEIGHBORS = wp.constant(6)  # fewer fluid and wall neighbours (self included): a splash (a flat surface's top layer has 18 at H = 2d)


@wp.func
def surface_carried(
    i: int, total: float, first_moment: wp.vec3, neighbors: int, p: SphParams, max_offset: float, offset: wp.array(dtype=float)
) -> float:
    """rho_i = s_i + o_i from the sum ``total`` and the first moment sum m grad W + sum psi_b grad W of particle i
    (:func:`compute_density_surface_carried` says why): o_i kept while a free surface cuts the support, set to
    min(max(rho0 - s_i, 0), ``max_offset``) on arrival, 0 inside or in a splash; writes o_i to ``offset``."""
    used = total
    carried_offset = float(0.0)
    if neighbors >= SPLASH_NEIGHBORS and wp.length(first_moment) * p.support > SURFACE_FIRST_MOMENT * p.rest_density:
        carried_offset = offset[i]
        if carried_offset <= 0.0:  # new to the surface (or never short of rho0 there): it starts at rest density
            carried_offset = wp.min(wp.max(p.rest_density - total, 0.0), max_offset)
        used = total + carried_offset
    offset[i] = carried_offset
    return used


@range_safe
@wp.kernel
def compute_density_surface_carried(
    x: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
    max_offset: float,
    offset: wp.array(dtype=float),
    rho: wp.array(dtype=float),
):
    """The summed density s_i = sum m W (as :func:`compute_density`), but where a free surface cuts the support the
    carried one, rho_i = s_i + o_i (``density = "surface_carried"`` of PCISPH and DFSPH): o_i = min(max(rho0 - s_i, 0),
    ``max_offset``) when the particle comes to the surface (so it starts there at rest density), then unchanged while it
    stays (so its density changes as the sum does: it is carried along the particle's path), and 0 inside the fluid.
    ``max_offset`` is twice a flat surface's shortfall (Model.surface_deficit, 0.124 rho0 for Wendland C2 at H = 2d): a
    splash that lands with a few neighbours is not given the rest density it would need most of a support to reach.

    A free surface cuts the support where |sum_j V_j grad W_ij + sum_b V_b grad W_ib| H > 0.5 (V = m / rho0, psi_b / rho0;
    about 1 on the top layer of a flat surface of the rest lattice, 0 inside it and beside walls that continue it). There
    the sum falls short of rho0 with no expansion (0.88 rho0 on that top layer), so the summed density gives the layer no
    pressure and nothing holds its particles apart sideways: still water churns (docs/method.md). Carried along the
    particle's path, the top layer starts at rho0 and keeps what a squeeze added, so the solve pushes it back to where it
    was. o_i is fixed on arrival, not a running maximum of the deficit: a surface particle that stretched (a crest) and
    then came back would otherwise carry the stretch as compression. A particle with fewer than 6 neighbours (a splash)
    carries nothing.
    """
    i = wp.tid()
    xi = x[i]
    total = float(0.0)
    first_moment = wp.vec3(0.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:
        j = fluid.index[i, k]
        d = pair_vector(xi, x[j], p)
        total += p.mass * sph_w(wp.length(d), p.support, p.kernel)
        if j != i:
            first_moment += p.mass * sph_grad_w(d, p.support, p.kernel)
        k += 1
    k = int(0)
    k_end = bnd.count[i]
    while k < k_end:
        b = bnd.index[i, k]
        d = pair_vector(xi, bx[b], p)
        total += bpsi[b] * sph_w(wp.length(d), p.support, p.kernel)
        first_moment += bpsi[b] * sph_grad_w(d, p.support, p.kernel)
        k += 1
    rho[i] = surface_carried(i, total, first_moment, fluid.count[i] + bnd.count[i], p, max_offset, offset)


@range_safe
@wp.kernel
def compute_density_and_gradients(
    x: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
    surface: int,
    max_offset: float,
    offset: wp.array(dtype=float),
    grad_fluid: wp.array2d(dtype=wp.vec3),
    grad_boundary: wp.array2d(dtype=wp.vec3),
    grad_boundary_sum: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
):
    """DFSPH's density pass: the summed density (``surface`` 0, as :func:`compute_density`) or the surface-carried one
    (``surface`` 1, as :func:`compute_density_surface_carried`), bitwise, and in the same walk the step's grad W_ij
    (0 in the self slot) and grad W_ib per neighbour slot and the walls' sum of V_b grad W_ib = (psi_b / rho0) grad W_ib,
    which every DFSPH walk of the step and the force and method walks read (solver/pressure/dfsph.py, solver/forces.py,
    solver/turbulence/vorticity.py): the positions hold still from here to the drift."""
    i = wp.tid()
    xi = x[i]
    total = float(0.0)
    first_moment = wp.vec3(0.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:
        j = fluid.index[i, k]
        d = pair_vector(xi, x[j], p)
        total += p.mass * sph_w(wp.length(d), p.support, p.kernel)
        gw = wp.vec3(0.0)
        if j != i:
            gw = sph_grad_w(d, p.support, p.kernel)
            first_moment += p.mass * gw
        grad_fluid[i, k] = gw
        k += 1
    gb = wp.vec3(0.0)
    k = int(0)
    k_end = bnd.count[i]
    while k < k_end:
        b = bnd.index[i, k]
        d = pair_vector(xi, bx[b], p)
        total += bpsi[b] * sph_w(wp.length(d), p.support, p.kernel)
        gw = sph_grad_w(d, p.support, p.kernel)
        first_moment += bpsi[b] * gw
        grad_boundary[i, k] = gw
        gb += (bpsi[b] / p.rest_density) * gw
        k += 1
    grad_boundary_sum[i] = gb
    used = total
    if surface != 0:
        used = surface_carried(i, total, first_moment, fluid.count[i] + bnd.count[i], p, max_offset, offset)
    rho[i] = used


@wp.kernel
def compute_boundary_psi(
    bx: wp.array(dtype=wp.vec3),
    bnd_self: NeighborList,
    p: SphParams,
    bpsi: wp.array(dtype=float),
):
    """Akinci et al. 2012: psi_b = rho0 / sum_k W(x_b - x_k) over boundary neighbours k (self included)."""
    b = wp.tid()
    s = float(0.0)
    k = int(0)
    k_end = bnd_self.count[b]
    while k < k_end:
        j = bnd_self.index[b, k]
        s += sph_w(wp.length(pair_vector(bx[b], bx[j], p)), p.support, p.kernel)
        k += 1
    bpsi[b] = p.boundary_psi_scale * p.rest_density / s


@wp.struct
class ContinuityParams:
    """The continuity equation's density diffusion (delta-SPH, Fourtakas et al. 2019)."""

    diffusion: float  # delta h c0 [m^2/s], h = H / 2; 0 = no diffusion
    renormalise: int  # 1: the fluid sum's kernel gradient by A_i^-1 away from walls (solver.wcsph.rate_gradient = "renormalised"); 0: 1/M
    stiffness: float  # C_B = rho0 c0^2 / gamma of the Tait equation [Pa]
    inverse_exponent: float  # 1 / gamma


@range_safe
@wp.kernel
def continuity_density_rate(
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
    cp: ContinuityParams,
    rate: wp.array(dtype=float),
):
    """d rho_i / dt = sum_j m v_ij . grad W_ij + sum_b psi_b v_i . grad W_ib  (walls at rest)
    + 2 delta h c0 sum_j (rho_j - rho_i - rho_ji^H) (x_ji . grad W_ij) / (|x_ij|^2 + 0.01 H^2) m / rho_j,

    rho_ji^H = rho0 ((1 + rho0 g . x_ji / C_B)^(1/gamma) - 1): the density step of the hydrostatic pressure between
    the pair, which the diffusion leaves alone (Fourtakas et al. 2019; Molteni & Colagrossi 2009 without it). The first
    two sums, the time derivative of the density summation at fixed psi_b, are scaled by p.gradient_scale = 1/M as
    WCSPH's pressure force is (solver/model.py), so the pair stays energy-consistent; the diffusion runs over fluid
    pairs only. Away from walls (no wall neighbour) the fluid sum's kernel gradient is renormalised instead by A_i^-1,
    A_i = -sum_j (m / rho_j) grad W_ij (x) x_ij (M I on the rest lattice), where det A_i > 0.3: the rate is then -rho div u
    exactly for a linear velocity on any arrangement, so a solenoidal flow that strains the lattice adds no density (on
    1/M the 3D vortex's carried density rose 2.9 % and held the lost kinetic energy as compression,
    docs/benchmarks/cpu/tgv3d_density.json). Next to walls the scalar 1/M keeps the wall term's balance.
    ``solver.wcsph.rate_gradient = "lattice"`` (cp.renormalise = 0) keeps 1/M everywhere.
    """
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    rhoi = rho[i]
    eps = 0.01 * p.support * p.support
    rate_i = float(0.0)
    diffusion = float(0.0)
    # renormalised: A_i = -sum_j V_j grad W_ij x_ij^T (M I on the rest lattice) and B_i = sum_j m grad W_ij (v_i - v_j)^T in
    # the same walk; the fluid sum is then tr(A_i^-1 B_i) = sum_j m (v_i - v_j) . A_i^-1 grad W_ij
    a = wp.mat33(0.0)
    bmat = wp.mat33(0.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:
        j = fluid.index[i, k]
        if j != i:
            d = pair_vector(xi, x[j], p)
            g = sph_grad_w(d, p.support, p.kernel)
            if cp.renormalise != 0:
                a -= (p.mass / rho[j]) * wp.outer(g, d)
                bmat += p.mass * wp.outer(g, vi - v[j])
            else:
                rate_i += p.mass * wp.dot(vi - v[j], g)
            if cp.diffusion > 0.0:
                rhoj = rho[j]
                hydro = p.rest_density * (wp.pow(wp.max(1.0 - p.rest_density * wp.dot(p.gravity, d) / cp.stiffness, 1.0e-3), cp.inverse_exponent) - 1.0)
                diffusion += (rhoj - rhoi - hydro) * (-wp.dot(d, g)) / (wp.dot(d, d) + eps) * (p.mass / rhoj)
        k += 1
    if cp.renormalise != 0:
        ainv = wp.identity(n=3, dtype=float) * p.gradient_scale
        if bnd.count[i] == 0 and wp.abs(wp.determinant(a)) > 0.3:  # else (walls, thin splashes: a truncated support) the rest lattice's 1/M
            ainv = wp.inverse(a)
        rate_i = wp.trace(ainv * bmat)
    k = int(0)
    k_end = bnd.count[i]
    while k < k_end:
        b = bnd.index[i, k]
        if cp.renormalise != 0:
            rate_i += bpsi[b] * p.gradient_scale * wp.dot(vi, sph_grad_w(pair_vector(xi, bx[b], p), p.support, p.kernel))
        else:
            rate_i += bpsi[b] * wp.dot(vi, sph_grad_w(pair_vector(xi, bx[b], p), p.support, p.kernel))
        k += 1
    if cp.renormalise == 0:
        rate_i = rate_i * p.gradient_scale
    rate[i] = rate_i + 2.0 * cp.diffusion * diffusion


@range_safe
@wp.kernel
def integrate_density(rate: wp.array(dtype=float), dt: wp.array(dtype=float), floor: float, rho: wp.array(dtype=float)):
    """rho_i^{t+dt} = max(rho_i^t + dt d rho_i/dt, floor) (the rate from x_t and the drift's velocity u_{t+1/2}).

    floor = rho0 where the pressure is clamped at 0 (free surfaces): a density below rho0 would carry no pressure,
    only a deficit that a splash particle would have to make up before a wall or the water pushed back on it (without
    the floor, a dam break at d = 4 cm lost a particle through a wall at t = 0.68 s with densities down to 349 kg/m^3).
    """
    i = wp.tid()
    rho[i] = wp.max(rho[i] + dt[0] * rate[i], floor)
