"""Small-scale vorticity: the SSV model (Section 4.5, Algorithm 1, Eqs. 8-11 and 13).

The resolved SPH velocity u is split as u = u_bar + u' by the low-pass filter of Eq. 10 over h_e = 2H:
    u_bar_i = (1 - alpha) u_i + alpha sum_j u_j S_ij(h_e) / sum_j S_ij(h_e)
    tau_i = filter(u u^T)_i - u_bar_i u_bar_i^T            (Eq. 9, Algorithm 1 steps 1-2, one neighbour walk)
    f_i^sgs = div tau_i = sum_j V_j (tau_j - tau_i) grad W_ij   (row-wise divergence, Appendix A, Eq. 13)
    omega_i^S = |div tau_i| (curl u')_i                       (Eq. 11; unit m/s^3)
The filter is its own kernel (its walk is the cell grid over 2H); the divergence and the curl of u'
are pair terms of the fused H walk (solver/turbulence/vorticity.py).
"""

import warp as wp

from ..cell_grid import CellGridView, row_range, row_span
from ..kernels import filter_s
from ..model import SphParams
from ..neighbors import image_active, image_count, image_offset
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
def div_tau_pair(tau_i: wp.mat33, tau_j: wp.mat33, volume_j: float, grad: wp.vec3) -> wp.vec3:
    """Pair term of Eq. 13: V_j (tau_j - tau_i) grad W_ij."""
    return volume_j * ((tau_j - tau_i) * grad)


@wp.func
def small_scale_vorticity(div_tau: wp.vec3, curl_u_prime: wp.vec3) -> wp.vec3:
    """Eq. 11: omega^S = |div tau| curl u'."""
    return wp.length(div_tau) * curl_u_prime
