"""Small-scale vorticity: the SSV model (Section 4.5, Algorithm 1, Eqs. 8-11 and 13).

The resolved SPH velocity u is split as u = u_bar + u' by the low-pass filter of Eq. 10 over h_e = 2H:
    u_bar_i = (1 - alpha) u_i + alpha sum_j u_j S_ij(h_e) / sum_j S_ij(h_e)
    tau_i = filter(u u^T)_i - u_bar_i u_bar_i^T            (Eq. 9, Algorithm 1 steps 1-2, one neighbour walk)
    f_i^sgs = div tau_i = sum_j V_j (tau_j - tau_i) grad W_ij   (row-wise divergence, Appendix A, Eq. 13)
    omega_i^S = |div tau_i| (curl u')_i                       (Eq. 11; unit m/s^3)
The filter has two forms (``turbulence.small.filter``):
- ``"direct"``: Eq. 10 as written, one walk of the cell grid over h_e (about 270 neighbours at h_e = 2H);
- ``"three_pass"`` (default): the same filter as three Shepard passes over the H neighbour lists, each with the
  weight K(r) = (1 - (r / R)^2)^(3/2), R = h_e / 2. The passes convolve K with itself; the composite's second
  moment is 3 R^2 / 8 per axis against S(h_e)'s h_e^2 / 11 (+3 %), and the u' it leaves of a sine wave lies within
  +4.0 / -1.9 % of the direct filter's on the rest lattice (+3.9 / -3.3 % along a diagonal) and within 3.1 % in the
  continuum, at every resolved wavelength (lab/ssv_filter.py, docs/benchmarks/cpu/ssv_filter.json). About 3 x 33 neighbour reads instead of
  about 550 candidates. Two passes cannot match: a weight that vanishes at R = H reaches at most 0.33 H^2 on the
  lattice (d = H / 2) against 0.36.
The divergence and the curl of u' are pair terms of the fused H walk (solver/turbulence/vorticity.py).
"""

import warp as wp

from ..cell_grid import CellGridView, row_range, row_span
from ..kernels import filter_s
from ..model import SphParams
from ..neighbors import NeighborList, image_active, image_count, image_offset, pair_vector
from ..passes import range_safe


@range_safe
@wp.kernel
def ssv_filter_velocity(
    grid: CellGridView,
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    p: SphParams,
    use_images: int,
    filter_radius: float,
    alpha: float,
    u_prime: wp.array(dtype=wp.vec3),
    tau: wp.array(dtype=wp.mat33),
):
    """Algorithm 1 in one neighbour walk: u' = u - u_bar with u_bar of Eq. 10, tau = filter(u u^T) - u_bar u_bar^T.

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
    for s in range(image_count(use_images)):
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
    u_prime[i] = ui - ub
    tau[i] = uu - wp.outer(ub, ub)


@wp.func
def pass_weight(r2: float, radius2: float) -> float:
    """One filter pass's weight K = (1 - r^2 / R^2)^(3/2) for r < R (the three-pass form of Eq. 10, module docstring)."""
    k = float(0.0)
    if r2 < radius2:
        t = 1.0 - r2 / radius2
        k = t * wp.sqrt(t)
    return k


@wp.func
def symmetric_upper(u: wp.vec3) -> wp.vec3:
    """The off-diagonal entries (xy, xz, yz) of u u^T."""
    return wp.vec3(u[0] * u[1], u[0] * u[2], u[1] * u[2])


@range_safe
@wp.kernel
def ssv_filter_first_pass(
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    p: SphParams,
    pass_radius: float,
    mean_u: wp.array(dtype=wp.vec3),
    mean_uu_diag: wp.array(dtype=wp.vec3),
    mean_uu_off: wp.array(dtype=wp.vec3),
):
    """First pass of the three-pass filter: the K-weighted Shepard means of u and u u^T over R (the fluid lists, R <= H)."""
    i = wp.tid()
    xi = x[i]
    ui = vel[i]
    acc = ui  # the particle itself, K(0) = 1
    acc_diag = wp.cw_mul(ui, ui)
    acc_off = symmetric_upper(ui)
    ws = float(1.0)
    r2_max = pass_radius * pass_radius
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:  # not range(): see build_neighbor_list
        j = fluid.index[i, k]
        if j != i:
            d = pair_vector(xi, x[j], p)
            w = pass_weight(wp.dot(d, d), r2_max)
            uj = vel[j]
            acc += w * uj
            acc_diag += w * wp.cw_mul(uj, uj)
            acc_off += w * symmetric_upper(uj)
            ws += w
        k += 1
    mean_u[i] = acc / ws
    mean_uu_diag[i] = acc_diag / ws
    mean_uu_off[i] = acc_off / ws


@wp.func
def mean_of_means(i: int, xi: wp.vec3, x: wp.array(dtype=wp.vec3), fluid: NeighborList, p: SphParams, r2_max: float,
                  mean_u: wp.array(dtype=wp.vec3), mean_uu_diag: wp.array(dtype=wp.vec3), mean_uu_off: wp.array(dtype=wp.vec3)):
    """The K-weighted Shepard means over R of the previous pass's means of u, diag(u u^T) and its upper triangle."""
    acc = mean_u[i]
    acc_diag = mean_uu_diag[i]
    acc_off = mean_uu_off[i]
    ws = float(1.0)
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:
        j = fluid.index[i, k]
        if j != i:
            d = pair_vector(xi, x[j], p)
            w = pass_weight(wp.dot(d, d), r2_max)
            acc += w * mean_u[j]
            acc_diag += w * mean_uu_diag[j]
            acc_off += w * mean_uu_off[j]
            ws += w
        k += 1
    return acc / ws, acc_diag / ws, acc_off / ws


@range_safe
@wp.kernel
def ssv_filter_middle_pass(
    x: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    p: SphParams,
    pass_radius: float,
    mean_u: wp.array(dtype=wp.vec3),
    mean_uu_diag: wp.array(dtype=wp.vec3),
    mean_uu_off: wp.array(dtype=wp.vec3),
    out_u: wp.array(dtype=wp.vec3),
    out_uu_diag: wp.array(dtype=wp.vec3),
    out_uu_off: wp.array(dtype=wp.vec3),
):
    """Second pass: the means of the first pass's means."""
    i = wp.tid()
    m, dg, of = mean_of_means(i, x[i], x, fluid, p, pass_radius * pass_radius, mean_u, mean_uu_diag, mean_uu_off)
    out_u[i] = m
    out_uu_diag[i] = dg
    out_uu_off[i] = of


@range_safe
@wp.kernel
def ssv_filter_last_pass(
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    p: SphParams,
    pass_radius: float,
    alpha: float,
    mean_u: wp.array(dtype=wp.vec3),
    mean_uu_diag: wp.array(dtype=wp.vec3),
    mean_uu_off: wp.array(dtype=wp.vec3),
    u_prime: wp.array(dtype=wp.vec3),
    tau: wp.array(dtype=wp.mat33),
):
    """Third pass: the means of the second pass's means, then Eq. 10's blend, u' and tau (Eq. 9), as
    :func:`ssv_filter_velocity` does after its one walk."""
    i = wp.tid()
    ui = vel[i]
    m, dg, of = mean_of_means(i, x[i], x, fluid, p, pass_radius * pass_radius, mean_u, mean_uu_diag, mean_uu_off)
    ub = (1.0 - alpha) * ui + alpha * m
    filtered = wp.mat33(dg[0], of[0], of[1], of[0], dg[1], of[2], of[1], of[2], dg[2])
    uu = (1.0 - alpha) * wp.outer(ui, ui) + alpha * filtered
    u_prime[i] = ui - ub
    tau[i] = uu - wp.outer(ub, ub)


@wp.func
def div_tau_pair(tau_i: wp.mat33, tau_j: wp.mat33, volume_j: float, grad: wp.vec3) -> wp.vec3:
    """Pair term of Eq. 13: V_j (tau_j - tau_i) grad W_ij."""
    return volume_j * ((tau_j - tau_i) * grad)


@wp.func
def small_scale_vorticity(div_tau: wp.vec3, curl_u_prime: wp.vec3) -> wp.vec3:
    """Eq. 11: omega^S = |div tau| curl u'."""
    return wp.length(div_tau) * curl_u_prime


def three_pass_filter(launch, n: int, x, vel, lists, params, pass_radius: float, alpha: float, means, u_prime, tau) -> None:
    """The three-pass form of Eq. 10 on n particles: ``means`` holds two passes' (u, diag u u^T, upper u u^T) arrays,
    ping-ponged; writes u' and tau. ``launch(kernel, dim, inputs)`` runs one kernel (solver/passes.py's Launcher)."""
    first, second = means
    launch(ssv_filter_first_pass, n, [x, vel, lists, params, pass_radius, *first])
    launch(ssv_filter_middle_pass, n, [x, lists, params, pass_radius, *first, *second])
    launch(ssv_filter_last_pass, n, [x, vel, lists, params, pass_radius, alpha, *second, u_prime, tau])
