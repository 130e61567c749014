"""Normal-scale vorticity: the SPH curl (Eq. 3), with the first-order kernel-gradient correction.

The paper's Eq. 3 in the difference form, omega_i = sum_j V_j (u_i - u_j) x grad W_ij, is zero for a
uniform translation on any distribution but gives 2 Omega for a rigid rotation only where the
neighbourhood is complete (its first moment L_i = sum_j V_j (x_j - x_i) (x) grad W_ij is the identity on
the rest lattice, not at a free surface or among disordered particles). The walk therefore accumulates
the velocity gradient G_i = sum_j V_j (u_j - u_i) (x) grad W_ij and L_i, and takes the curl of
G_i L_i^-1 (Bonet & Lok 1999): exact for every linear velocity field wherever L_i is well conditioned,
the plain form elsewhere (splashes of a few particles, a kernel with neighbours in one plane). The test is
scale-free, det L / (|L|_F^2 / 3)^(3/2) > MIN_MOMENT_CONDITION: 1 for L = c I, about 0.8 at a flat free
surface of the rest lattice, 0 for a moment of rank 2 (the instant kernels' L is far from I in size: their
volumes come from the sparse kernel set).
"""

import warp as wp

MIN_MOMENT_CONDITION = wp.constant(0.05)


@wp.func
def curl_pair(ui: wp.vec3, uj: wp.vec3, volume_j: float, grad: wp.vec3) -> wp.vec3:
    """Pair term of Eq. 3 (uncorrected): V_j (u_i - u_j) x grad W_ij."""
    return volume_j * wp.cross(ui - uj, grad)


@wp.func
def gradient_pair(delta_j: wp.vec3, volume_j: float, grad: wp.vec3) -> wp.mat33:
    """V_j (f_j - f_i) (x) grad W_ij: a pair's share of grad f (f = u: G; f = x: the moment L)."""
    return volume_j * wp.outer(delta_j, grad)


@wp.func
def curl_of_gradient(a: wp.mat33) -> wp.vec3:
    """The curl of a velocity gradient a[p, q] = d u_p / d x_q."""
    return wp.vec3(a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1])


@wp.func
def well_conditioned(moment: wp.mat33) -> bool:
    """det L / (|L|_F^2 / 3)^(3/2) > MIN_MOMENT_CONDITION: L can be inverted without amplifying noise."""
    size = wp.ddot(moment, moment) / 3.0
    ok = False
    if size > 0.0:
        ok = wp.determinant(moment) > MIN_MOMENT_CONDITION * size * wp.sqrt(size)
    return ok


@wp.func
def corrected_gradient(gradient: wp.mat33, moment: wp.mat33) -> wp.mat33:
    """G L^-1: exact for linear velocity fields where L is well conditioned; G elsewhere."""
    a = gradient
    if well_conditioned(moment):
        a = gradient * wp.inverse(moment)
    return a
