"""Particle vorticity at the normal and small scales, its evolution (Eq. 12) and confinement (Eq. 6).

Normal scale (Eq. 3, written in the volume-weighted difference form that is exact
for a rigid rotation on any particle distribution):
    omega_i^N = sum_j (m / rho_j) (u_i - u_j) x grad W_ij
Small scale, the SSV model (Section 4.5, Algorithm 1, Eqs. 8-11), with the
resolved SPH velocity u split as u = u_bar + u' by the low-pass filter of Eq. 10:
    u_bar_i = (1 - alpha) u_i + alpha sum_j u_j S_ij(h_e) / sum_j S_ij(h_e)
    tau_i = filter(u u^T)_i - u_bar_i u_bar_i^T            (Eq. 9, Algorithm 1 steps 1-2, one neighbour walk)
    f_i^sgs = div tau_i   (row-wise divergence, Appendix A, Eq. 13)
    omega_i^S = |div tau_i| (curl u')_i                       (Eq. 11)
Evolution of the carried vorticity w of each scale (Eq. 12):
    dw/dt = nu lap(w) + T,   T = source_rate (omega_computed - w),   then w *= exp(-attenuation dt)
Confinement (Eq. 6, Steinhoff & Underhill 1994):
    eta_i = sum_j (m / rho_j) (|w_j| - |w_i|) grad W_ij,   N_i = eta_i / |eta_i|,   f_i = k epsilon (N_i x w_i)
"""

import warp as wp

from ..cell_grid import CellGridView, row_range, row_span
from ..forces import viscosity_pair, wall_viscosity_pair
from ..kernels import cubic_grad_w, filter_s
from ..model import SphParams
from ..neighbors import NeighborList, image_active, image_offset, pair_vector


@wp.kernel
def ssv_filter_velocity(
    grid: CellGridView,
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    p: SphParams,
    use_images: int,
    filter_radius: float,
    alpha: float,
    u_bar: wp.array(dtype=wp.vec3),
    u_prime: wp.array(dtype=wp.vec3),
    tau: wp.array(dtype=wp.mat33),
):
    """Algorithm 1 in one neighbour walk: u_bar (Eq. 10), u' = u - u_bar, tau = filter(u u^T) - u_bar u_bar^T.

    Step 2 of Algorithm 1 filters the products (u_j)(u_j)^T, which depend on the
    neighbours' velocities only, so both filters share the walk over h_e.
    """
    i = wp.tid()
    xi = x[i]
    ui = vel[i]
    ids = grid.ids
    acc = wp.vec3(0.0)
    # the filtered u u^T is symmetric: accumulate its diagonal and its upper triangle (xy, xz, yz)
    acc_diag = wp.vec3(0.0)
    acc_off = wp.vec3(0.0)
    ws = float(0.0)
    r2_max = filter_radius * filter_radius
    shifts = int(1)
    if use_images != 0:
        shifts = 27
    for s in range(shifts):
        if image_active(s, xi, filter_radius, p):
            q = xi + image_offset(s, p)
            span = row_span(grid, q, filter_radius)
            for kz in range(span[2], span[3] + 1):
                for ky in range(span[0], span[1] + 1):
                    run = row_range(grid, q, r2_max, ky, kz)
                    t = run[0]
                    while t < run[1]:  # not range(): see build_neighbor_list
                        j = ids[t]
                        d = q - x[j]
                        r2 = wp.dot(d, d)
                        if r2 < r2_max:  # ~1/2 of the walk's candidates lie outside h_e: no velocity load for them
                            sw = filter_s(r2, r2_max)
                            uj = vel[j]
                            acc += sw * uj
                            acc_diag += sw * wp.cw_mul(uj, uj)
                            acc_off += sw * wp.vec3(uj[0] * uj[1], uj[0] * uj[2], uj[1] * uj[2])
                            ws += sw
                        t += 1
    ub = ui
    uu = wp.outer(ui, ui)
    if ws > 0.0:
        ub = (1.0 - alpha) * ui + alpha * (acc / ws)
        dg = acc_diag / ws
        of = acc_off / ws
        filtered = wp.mat33(dg[0], of[0], of[1], of[0], dg[1], of[2], of[1], of[2], dg[2])
        uu = (1.0 - alpha) * uu + alpha * filtered
    u_bar[i] = ub
    u_prime[i] = ui - ub
    tau[i] = uu - wp.outer(ub, ub)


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


# ---------------------------------------------------------------------------------------------
# Fused passes: one neighbour walk computes what several passes need (docs/performance.md,
# Finding 9). Each quantity keeps the arithmetic, and on the CPU the bits, of the single-purpose
# kernels these replaced (sph_curl, ssv_vorticity, evolve_vorticity, confinement_force).


@wp.kernel
def vorticity_walk(
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
    do_viscosity: int,
    do_curl: int,
    do_ssv: int,
    tau: wp.array(dtype=wp.mat33),
    u_prime: wp.array(dtype=wp.vec3),
    accel_ext: wp.array(dtype=wp.vec3),
    omega_normal: wp.array(dtype=wp.vec3),
    force_sgs: wp.array(dtype=wp.vec3),
    omega_small: wp.array(dtype=wp.vec3),
):
    """One walk over the fluid neighbours (and, for viscosity, the boundary ones) for:

    - viscosity on the Hermite u_t (forces.py's Laplacian, fluid and wall terms): accel_ext = a^v;
    - the normal scale's SPH curl, omega_i^N = sum_j (m/rho_j) (u_i - u_j) x grad W_ij (Eq. 3);
    - the SSV f^sgs = div tau = sum_j (m/rho_j) (tau_j - tau_i) grad W_ij (Eq. 13) and
      omega^S = |div tau| curl u' (Eq. 11), tau and u' from :func:`ssv_filter_velocity`.
    """
    i = wp.tid()
    xi = x[i]
    ui = vel[i]
    eps = 0.01 * p.support * p.support
    visc = wp.vec3(0.0)
    w = wp.vec3(0.0)
    div = wp.vec3(0.0)
    curl = wp.vec3(0.0)
    ti = wp.mat33(0.0)
    upi = wp.vec3(0.0)
    if do_ssv != 0:
        ti = tau[i]
        upi = u_prime[i]
    fluid_viscosity = do_viscosity != 0 and p.viscosity_coeff > 0.0
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:  # not range(): Warp's CPU code for a run-time range is slower (solver/cell_grid.py)
        j = fluid.index[i, k]
        if j != i:
            d = pair_vector(xi, x[j], p)
            g = cubic_grad_w(d, p.support)
            if fluid_viscosity:
                visc += viscosity_pair(ui, vel[j], rho[j], d, g, eps, p)
            if do_curl != 0:
                w += (p.mass / rho[j]) * wp.cross(ui - vel[j], g)
            if do_ssv != 0:
                vol = p.mass / rho[j]
                div += vol * ((tau[j] - ti) * g)
                curl += vol * wp.cross(upi - u_prime[j], g)
        k += 1
    if do_viscosity != 0:
        if p.boundary_viscosity_coeff > 0.0:
            k = int(0)
            k_end = bnd.count[i]
            while k < k_end:
                b = bnd.index[i, k]
                d = pair_vector(xi, bx[b], p)
                g = cubic_grad_w(d, p.support)
                visc += wall_viscosity_pair(ui, bpsi[b], d, g, eps, p)
                k += 1
        accel_ext[i] = visc
    if do_curl != 0:
        omega_normal[i] = w
    if do_ssv != 0:
        force_sgs[i] = div
        omega_small[i] = wp.length(div) * curl


@wp.struct
class ScaleState:
    """One vorticity scale's arrays and constants for the fused evolution and confinement."""

    computed: wp.array(dtype=wp.vec3)  # this step's omega of the scale
    carried: wp.array(dtype=wp.vec3)  # w, carried between steps
    carried_next: wp.array(dtype=wp.vec3)  # Eq. 12's output, committed into ``carried`` by confine_all
    source_rate: float
    attenuation: float
    strength: float  # k epsilon of Eq. 6
    enabled: int


@wp.func
def _evolved(sc: ScaleState, i: int, wi: wp.vec3, lap: wp.vec3, nu: float, h: float) -> wp.vec3:
    relax = wp.min(sc.source_rate * h, 1.0)
    w = wi + h * nu * lap + relax * (sc.computed[i] - wi)
    return w * wp.exp(-sc.attenuation * h)


@wp.kernel
def evolve_all(
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    p: SphParams,
    nu: float,
    dt: wp.array(dtype=float),
    large: ScaleState,
    normal: ScaleState,
    small: ScaleState,
):
    """One explicit step of Eq. 12 for every enabled scale, in one walk (the scales share the diffusion weights).

    lap(w)_i = sum_j 2 (m/rho_j) (x_ij . grad W_ij) / (|x_ij|^2 + 0.01 H^2) (w_i - w_j), only when nu > 0;
    w <- (w + dt nu lap(w) + min(source_rate dt, 1) (omega_computed - w)) exp(-attenuation dt).
    """
    i = wp.tid()
    h = dt[0]
    wl = wp.vec3(0.0)
    wn = wp.vec3(0.0)
    wsm = wp.vec3(0.0)
    if large.enabled != 0:
        wl = large.carried[i]
    if normal.enabled != 0:
        wn = normal.carried[i]
    if small.enabled != 0:
        wsm = small.carried[i]
    lap_l = wp.vec3(0.0)
    lap_n = wp.vec3(0.0)
    lap_s = wp.vec3(0.0)
    if nu > 0.0:
        xi = x[i]
        eps = 0.01 * p.support * p.support
        k = int(0)
        k_end = fluid.count[i]
        while k < k_end:
            j = fluid.index[i, k]
            if j != i:
                d = pair_vector(xi, x[j], p)
                g = cubic_grad_w(d, p.support)
                c = 2.0 * p.mass / rho[j] * wp.dot(d, g) / (wp.dot(d, d) + eps)
                if large.enabled != 0:
                    lap_l += c * (wl - large.carried[j])
                if normal.enabled != 0:
                    lap_n += c * (wn - normal.carried[j])
                if small.enabled != 0:
                    lap_s += c * (wsm - small.carried[j])
            k += 1
    if large.enabled != 0:
        large.carried_next[i] = _evolved(large, i, wl, lap_l, nu, h)
    if normal.enabled != 0:
        normal.carried_next[i] = _evolved(normal, i, wn, lap_n, nu, h)
    if small.enabled != 0:
        small.carried_next[i] = _evolved(small, i, wsm, lap_s, nu, h)


@wp.kernel
def confine_all(
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    p: SphParams,
    direction_large: wp.array(dtype=wp.vec3),
    large: ScaleState,
    normal: ScaleState,
    small: ScaleState,
    accel: wp.array(dtype=wp.vec3),
):
    """Eq. 6 for every enabled scale, added in the order large, normal, small; commits carried <- carried_next.

    a_i += k epsilon (N_i x w_i), N_i = eta_i / |eta_i|. The large scale's eta is interpolated from the
    instant kernels; the normal and small scales' is eta_i = sum_j (m/rho_j) (|w_j| - |w_i|) grad W_ij,
    from one walk. The walk reads only ``carried_next``, so each particle commits its own ``carried``.
    """
    i = wp.tid()
    a = accel[i]
    if large.enabled != 0:
        nd = direction_large[i]
        ln = wp.length(nd)
        if ln > 1.0e-12:
            a = a + large.strength * wp.cross(nd / ln, large.carried_next[i])
    wn = wp.vec3(0.0)
    ws = wp.vec3(0.0)
    mn = float(0.0)
    ms = float(0.0)
    if normal.enabled != 0:
        wn = normal.carried_next[i]
        mn = wp.length(wn)
    if small.enabled != 0:
        ws = small.carried_next[i]
        ms = wp.length(ws)
    if normal.enabled != 0 or small.enabled != 0:
        xi = x[i]
        eta_n = wp.vec3(0.0)
        eta_s = wp.vec3(0.0)
        k = int(0)
        k_end = fluid.count[i]
        while k < k_end:
            j = fluid.index[i, k]
            if j != i:
                g = cubic_grad_w(pair_vector(xi, x[j], p), p.support)
                if normal.enabled != 0:
                    eta_n += (p.mass / rho[j] * (wp.length(normal.carried_next[j]) - mn)) * g
                if small.enabled != 0:
                    eta_s += (p.mass / rho[j] * (wp.length(small.carried_next[j]) - ms)) * g
            k += 1
        if normal.enabled != 0:
            le = wp.length(eta_n)
            if le > 1.0e-12:
                a = a + normal.strength * wp.cross(eta_n / le, wn)
        if small.enabled != 0:
            le = wp.length(eta_s)
            if le > 1.0e-12:
                a = a + small.strength * wp.cross(eta_s / le, ws)
    accel[i] = a
    if large.enabled != 0:
        large.carried[i] = large.carried_next[i]
    if normal.enabled != 0:
        normal.carried[i] = wn
    if small.enabled != 0:
        small.carried[i] = ws
