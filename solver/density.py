"""Density summation over fluid and boundary neighbours (Akinci et al. 2012, Eq. 4 there)."""

import warp as wp

from .kernels import cubic_w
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
        rho += p.mass * cubic_w(wp.length(pair_vector(xi, x[j], p)), p.support)
        k += 1
    k = int(0)
    k_end = bnd.count[i]
    while k < k_end:
        b = bnd.index[i, k]
        rho += bpsi[b] * cubic_w(wp.length(pair_vector(xi, bx[b], p)), p.support)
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
        s += cubic_w(wp.length(pair_vector(bx[b], bx[j], p)), p.support)
        k += 1
    bpsi[b] = p.boundary_psi_scale * p.rest_density / s
