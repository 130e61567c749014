"""Vorticity confinement (Eq. 6, Steinhoff & Underhill 1994).

    eta_i = sum_j (m / rho_j) (|w_j| - |w_i|) grad W_ij,   N_i = eta_i / |eta_i|,   f_i = k epsilon (N_i x w_i)

For the large scale, N comes from the instant kernels (solver/turbulence/instant_kernels.py).
"""

import warp as wp

MIN_GRADIENT = wp.constant(1.0e-12)  # |eta| below this: no direction, no force


@wp.func
def eta_pair(volume_j: float, magnitude_j: float, magnitude_i: float, grad: wp.vec3) -> wp.vec3:
    """Pair term of eta: V_j (|w_j| - |w_i|) grad W_ij."""
    return (volume_j * (magnitude_j - magnitude_i)) * grad


@wp.func
def confinement_force(strength: float, unit_direction: wp.vec3, w: wp.vec3) -> wp.vec3:
    """f = k epsilon (N x w)."""
    return strength * wp.cross(unit_direction, w)
