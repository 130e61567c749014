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
from ..kernels import cubic_grad_w, filter_s
from ..model import SphParams
from ..neighbors import NeighborList, image_active, image_offset, pair_vector


@wp.kernel
def sph_curl(
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    p: SphParams,
    omega: wp.array(dtype=wp.vec3),
):
    """omega_i = sum_j (m/rho_j) (u_i - u_j) x grad W_ij (Eq. 3)."""
    i = wp.tid()
    xi = x[i]
    ui = vel[i]
    w = wp.vec3(0.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:  # not range(): Warp's CPU code for a run-time range is slower (solver/cell_grid.py)
        j = fluid.index[i, k]
        if j != i:
            g = cubic_grad_w(pair_vector(xi, x[j], p), p.support)
            w += (p.mass / rho[j]) * wp.cross(ui - vel[j], g)
        k += 1
    omega[i] = w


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
def ssv_vorticity(
    x: wp.array(dtype=wp.vec3),
    tau: wp.array(dtype=wp.mat33),
    u_prime: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    p: SphParams,
    force_sgs: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
):
    """f^sgs = div tau (Eq. 13) and omega^S = |div tau| curl u' (Eq. 11)."""
    i = wp.tid()
    xi = x[i]
    ti = tau[i]
    upi = u_prime[i]
    div = wp.vec3(0.0)
    curl = wp.vec3(0.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:
        j = fluid.index[i, k]
        if j != i:
            g = cubic_grad_w(pair_vector(xi, x[j], p), p.support)
            vol = p.mass / rho[j]
            div += vol * ((tau[j] - ti) * g)
            curl += vol * wp.cross(upi - u_prime[j], g)
        k += 1
    force_sgs[i] = div
    omega[i] = wp.length(div) * curl


@wp.kernel
def evolve_vorticity(
    x: wp.array(dtype=wp.vec3),
    omega_computed: wp.array(dtype=wp.vec3),
    carried_in: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    p: SphParams,
    nu: float,
    dt: wp.array(dtype=float),
    source_rate: float,
    attenuation: float,
    carried_out: wp.array(dtype=wp.vec3),
):
    """One explicit step of Eq. 12 for the carried vorticity w (diffusion only when nu > 0)."""
    i = wp.tid()
    h = dt[0]
    wi = carried_in[i]
    lap = wp.vec3(0.0)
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
                lap += (2.0 * p.mass / rho[j] * wp.dot(d, g) / (wp.dot(d, d) + eps)) * (wi - carried_in[j])
            k += 1
    relax = wp.min(source_rate * h, 1.0)
    w = wi + h * nu * lap + relax * (omega_computed[i] - wi)
    carried_out[i] = w * wp.exp(-attenuation * h)


@wp.kernel
def confinement_force(
    x: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    fluid: NeighborList,
    p: SphParams,
    strength: float,
    accel: wp.array(dtype=wp.vec3),
):
    """accel_i += k epsilon (N_i x omega_i), N = grad|omega| / |grad|omega|| (Eq. 6)."""
    i = wp.tid()
    xi = x[i]
    wi = omega[i]
    mi = wp.length(wi)
    eta = wp.vec3(0.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:
        j = fluid.index[i, k]
        if j != i:
            g = cubic_grad_w(pair_vector(xi, x[j], p), p.support)
            eta += (p.mass / rho[j] * (wp.length(omega[j]) - mi)) * g
        k += 1
    le = wp.length(eta)
    if le > 1.0e-12:
        accel[i] = accel[i] + strength * wp.cross(eta / le, wi)


@wp.kernel
def confinement_from_direction(
    direction: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
    strength: float,
    accel: wp.array(dtype=wp.vec3),
):
    """accel_i += k epsilon (N_i x omega_i) with N_i given (large scale: interpolated from instant kernels)."""
    i = wp.tid()
    n = direction[i]
    ln = wp.length(n)
    if ln > 1.0e-12:
        accel[i] = accel[i] + strength * wp.cross(n / ln, omega[i])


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
