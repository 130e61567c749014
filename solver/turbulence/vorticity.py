"""The method's fused neighbour walks, generated for the terms a scene switches on.

Each physical term has its own module and its per-pair ``@wp.func``: the SPH curl (Eq. 3,
:mod:`.normal`), the SSV filter, div tau and omega^S (Eqs. 9-11 and 13, :mod:`.ssv`), the carried
vorticity's evolution (Eq. 12, :mod:`.evolution`), confinement (Eq. 6, :mod:`.confinement`), and
viscosity (solver/forces.py). The walks here compose them so that one pass over the neighbour lists
serves every term that reads the same neighbours:

- :func:`vorticity_walk`: viscosity on the Hermite u_t, the normal-scale curl, the SSV div tau and curl u';
- :func:`evolve_walk`: Eq. 12 for every carried scale (the scales share the diffusion weights);
- :func:`confine_walk`: Eq. 6 for every scale, which also commits the carried vorticity.

Each is a kernel factory: the terms and scales are compile-time switches (``wp.static``), so a term
that is off is not in the generated code and its arrays need not exist (None / an empty struct field).
"""

from __future__ import annotations

import functools

import warp as wp

from ..forces import viscosity_pair, wall_viscosity_pair
from ..kernels import sph_grad_w
from ..model import SphParams
from ..neighbors import NeighborList, SlotGradients, pair_vector
from ..passes import range_safe
from .confinement import MIN_GRADIENT, confinement_force, confinement_weight, eta_pair
from .evolution import ScaleState, evolved, laplacian_weight
from .normal import corrected_gradient, curl_of_gradient, curl_pair, gradient_pair
from .ssv import div_tau_pair, small_scale_vorticity

SCALES = ("large", "normal", "small")


@range_safe
@wp.kernel
def apply_external_force(
    v_half: wp.array(dtype=wp.vec3),
    accel: wp.array(dtype=wp.vec3),
    accel_ext: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
):
    """u_{t+1/2} += dt f_ext; a_t += f_ext (so the next Hermite step sees the full acceleration)."""
    i = wp.tid()
    f = accel_ext[i]
    v_half[i] = v_half[i] + dt[0] * f
    accel[i] = accel[i] + f
    accel_ext[i] = wp.vec3(0.0)


@functools.lru_cache(maxsize=None)
def vorticity_walk(viscosity: bool, curl: bool, ssv: bool, cores: bool = False, cached: bool = False) -> wp.Kernel:
    """One walk of the fluid lists (and, for viscosity, the boundary lists) for the terms switched on.

    - ``viscosity``: forces.py's Laplacian on the Hermite u_t, fluid and wall terms: accel_ext = a^v;
    - ``curl``: omega_normal = curl(G L^-1) (Eq. 3 with the kernel-gradient correction, solver/turbulence/normal.py);
    - ``ssv``: div tau (Eq. 13) and omega_small = |div tau| curl u' (Eq. 11), tau and u' from the SSV filter;
    - ``cores``: each scale's confinement weight chi (solver/turbulence/confinement.py) from G L^-1 (normal) and
      grad u' / M (small), with chi_U's floor ``vorticity_floor`` = epsilon / H (0: no bound);
    - ``cached``: the pair gradients from the step's SlotGradients (DFSPH's density pass) instead of evaluated (the same bits).
    """

    def walk(
        x: wp.array(dtype=wp.vec3),
        vel: wp.array(dtype=wp.vec3),
        rho: wp.array(dtype=float),
        fluid: NeighborList,
        bx: wp.array(dtype=wp.vec3),
        bpsi: wp.array(dtype=float),
        bvelocity: wp.array(dtype=wp.vec3),
        bnd: NeighborList,
        gradients: SlotGradients,
        p: SphParams,
        tau: wp.array(dtype=wp.mat33),
        u_prime: wp.array(dtype=wp.vec3),
        accel_ext: wp.array(dtype=wp.vec3),
        omega_normal: wp.array(dtype=wp.vec3),
        omega_small: wp.array(dtype=wp.vec3),
        weight_normal: wp.array(dtype=float),
        weight_small: wp.array(dtype=float),
        numerical_viscosity: float,
        vorticity_floor: float,
    ):
        i = wp.tid()
        xi = x[i]
        ui = vel[i]
        rhoi = rho[i]
        eps = 0.01 * p.support * p.support
        visc = wp.vec3(0.0)
        grad_u = wp.mat33(0.0)
        moment = wp.mat33(0.0)
        div = wp.vec3(0.0)
        curl_up = wp.vec3(0.0)
        grad_up = wp.mat33(0.0)
        ti = wp.mat33(0.0)
        upi = wp.vec3(0.0)
        if wp.static(ssv):
            ti = tau[i]
            upi = u_prime[i]
        fluid_viscosity = wp.static(viscosity) and p.viscosity > 0.0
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
                if wp.static(viscosity):
                    if fluid_viscosity:
                        visc += viscosity_pair(ui, vel[j], rhoi, rho[j], d, g, eps, p)
                if wp.static(curl):
                    vol_j = p.mass / rho[j]
                    grad_u += gradient_pair(vel[j] - ui, vol_j, g)
                    moment += gradient_pair(-d, vol_j, g)
                if wp.static(ssv):
                    vol = p.mass / rho[j]
                    div += div_tau_pair(ti, tau[j], vol, g)
                    curl_up += curl_pair(upi, u_prime[j], vol, g)
                    if wp.static(cores):
                        grad_up += gradient_pair(u_prime[j] - upi, vol, g)
            k += 1
        if wp.static(viscosity):
            if p.boundary_viscosity > 0.0:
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
                    visc += wall_viscosity_pair(ui - bvelocity[b], rhoi, bpsi[b], d, g, eps, p)
                    k += 1
            accel_ext[i] = visc
        if wp.static(curl):
            a = corrected_gradient(grad_u, moment)
            omega_normal[i] = curl_of_gradient(a)
            if wp.static(cores):
                weight_normal[i] = confinement_weight(a, p, numerical_viscosity, vorticity_floor)
        if wp.static(ssv):
            omega_small[i] = small_scale_vorticity(div * p.gradient_scale, curl_up * p.gradient_scale)  # exact for linear fields on the rest lattice
            if wp.static(cores):
                weight_small[i] = confinement_weight(grad_up * p.gradient_scale, p, numerical_viscosity, vorticity_floor)

    return range_safe(wp.kernel(walk, module="unique"))


@functools.lru_cache(maxsize=None)
def evolve_walk(large: bool, normal: bool, small: bool, diffuse: bool, cached: bool = False) -> wp.Kernel:
    """One explicit step of Eq. 12 for every carried scale, in one walk (``diffuse``: nu > 0, the Laplacian walk; ``cached``:
    the pair gradients from the step's SlotGradients)."""

    def walk(
        x: wp.array(dtype=wp.vec3),
        rho: wp.array(dtype=float),
        fluid: NeighborList,
        gradients: SlotGradients,
        p: SphParams,
        dt: wp.array(dtype=float),
        large_scale: ScaleState,
        normal_scale: ScaleState,
        small_scale: ScaleState,
    ):
        i = wp.tid()
        h = dt[0]
        nu = p.viscosity  # nu over the lattice's shear moment, as the momentum's viscosity
        wl = wp.vec3(0.0)
        wn = wp.vec3(0.0)
        wsm = wp.vec3(0.0)
        if wp.static(large):
            wl = large_scale.carried[i]
        if wp.static(normal):
            wn = normal_scale.carried[i]
        if wp.static(small):
            wsm = small_scale.carried[i]
        lap_l = wp.vec3(0.0)
        lap_n = wp.vec3(0.0)
        lap_s = wp.vec3(0.0)
        if wp.static(diffuse):
            xi = x[i]
            k = int(0)
            k_end = fluid.count[i]
            while k < k_end:
                j = fluid.index[i, k]
                if j != i:
                    d = pair_vector(xi, x[j], p)
                    g = wp.vec3(0.0)
                    if wp.static(cached):
                        g = gradients.fluid[i, k]
                    else:
                        g = sph_grad_w(d, p.support, p.kernel)
                    c = laplacian_weight(d, g, rho[j], p)
                    if wp.static(large):
                        lap_l += c * (wl - large_scale.carried[j])
                    if wp.static(normal):
                        lap_n += c * (wn - normal_scale.carried[j])
                    if wp.static(small):
                        lap_s += c * (wsm - small_scale.carried[j])
                k += 1
        if wp.static(large):
            large_scale.carried_next[i] = evolved(large_scale, i, wl, lap_l, nu, h)
        if wp.static(normal):
            normal_scale.carried_next[i] = evolved(normal_scale, i, wn, lap_n, nu, h)
        if wp.static(small):
            small_scale.carried_next[i] = evolved(small_scale, i, wsm, lap_s, nu, h)

    return range_safe(wp.kernel(walk, module="unique"))


@wp.func
def scale_weight(sc: ScaleState, i: int, cores: bool) -> float:
    """chi_i of the scale under confine = "vortex_cores", else 1."""
    w = float(1.0)
    if cores:
        w = sc.weight[i]
    return w


@functools.lru_cache(maxsize=None)
def confine_walk(large: bool, normal: bool, small: bool, cores: bool = False, cached: bool = False) -> wp.Kernel:
    """Eq. 6 for every scale, added in the order large, normal, small; commits carried <- carried_next.

    a_i += k epsilon (N_i x w_i), N_i = eta_i / |eta_i|; with ``cores`` times the scale's weight chi_i. The large scale's eta is interpolated from the
    instant kernels; the normal and small scales' from one walk, which reads only ``carried_next``, so
    each particle commits its own ``carried``. ``cached``: the pair gradients from the step's SlotGradients.
    """
    walks = normal or small

    def walk(
        x: wp.array(dtype=wp.vec3),
        rho: wp.array(dtype=float),
        fluid: NeighborList,
        gradients: SlotGradients,
        p: SphParams,
        direction_large: wp.array(dtype=wp.vec3),
        large_scale: ScaleState,
        normal_scale: ScaleState,
        small_scale: ScaleState,
        accel: wp.array(dtype=wp.vec3),
    ):
        i = wp.tid()
        a = accel[i]
        if wp.static(large):
            nd = direction_large[i]
            ln = wp.length(nd)
            if ln > MIN_GRADIENT:
                a = a + confinement_force(large_scale.strength * scale_weight(large_scale, i, wp.static(cores)), nd / ln, large_scale.carried_next[i])
        wn = wp.vec3(0.0)
        ws = wp.vec3(0.0)
        mn = float(0.0)
        ms = float(0.0)
        if wp.static(normal):
            wn = normal_scale.carried_next[i]
            mn = wp.length(wn)
        if wp.static(small):
            ws = small_scale.carried_next[i]
            ms = wp.length(ws)
        if wp.static(walks):
            xi = x[i]
            eta_n = wp.vec3(0.0)
            eta_s = wp.vec3(0.0)
            k = int(0)
            k_end = fluid.count[i]
            while k < k_end:
                j = fluid.index[i, k]
                if j != i:
                    g = wp.vec3(0.0)
                    if wp.static(cached):
                        g = gradients.fluid[i, k]
                    else:
                        g = sph_grad_w(pair_vector(xi, x[j], p), p.support, p.kernel)
                    if wp.static(normal):
                        eta_n += eta_pair(p.mass / rho[j], wp.length(normal_scale.carried_next[j]), mn, g)
                    if wp.static(small):
                        eta_s += eta_pair(p.mass / rho[j], wp.length(small_scale.carried_next[j]), ms, g)
                k += 1
            if wp.static(normal):
                le = wp.length(eta_n)
                if le > MIN_GRADIENT:
                    a = a + confinement_force(normal_scale.strength * scale_weight(normal_scale, i, wp.static(cores)), eta_n / le, wn)
            if wp.static(small):
                le = wp.length(eta_s)
                if le > MIN_GRADIENT:
                    a = a + confinement_force(small_scale.strength * scale_weight(small_scale, i, wp.static(cores)), eta_s / le, ws)
        accel[i] = a
        if wp.static(large):
            large_scale.carried[i] = large_scale.carried_next[i]
        if wp.static(normal):
            normal_scale.carried[i] = wn
        if wp.static(small):
            small_scale.carried[i] = ws

    return range_safe(wp.kernel(walk, module="unique"))
