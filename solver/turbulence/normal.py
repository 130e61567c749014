"""Normal-scale vorticity: the SPH curl (Eq. 3).

Written in the volume-weighted difference form, which is exact for a rigid rotation on any particle
distribution and zero for a uniform translation:

    omega_i^N = sum_j (m / rho_j) (u_i - u_j) x grad W_ij
"""

import warp as wp


@wp.func
def curl_pair(ui: wp.vec3, uj: wp.vec3, volume_j: float, grad: wp.vec3) -> wp.vec3:
    """Pair term of Eq. 3: V_j (u_i - u_j) x grad W_ij."""
    return volume_j * wp.cross(ui - uj, grad)
