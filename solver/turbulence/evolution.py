"""Evolution of the carried vorticity w of each scale (Eq. 12).

    dw/dt = nu lap(w) + T,   T = source_rate (omega_computed - w),   then w *= exp(-attenuation dt)

stepped explicitly: w <- (w + dt nu lap(w) + min(source_rate dt, 1) (omega_computed - w)) exp(-attenuation dt),
with the SPH Laplacian lap(w)_i = sum_j 2 (m/rho_j) (x_ij . grad W_ij) / (|x_ij|^2 + 0.01 H^2) (w_i - w_j).
"""

import warp as wp

from ..model import SphParams


@wp.struct
class ScaleState:
    """One vorticity scale's arrays and constants for the fused evolution and confinement walks."""

    computed: wp.array(dtype=wp.vec3)  # this step's omega of the scale
    carried: wp.array(dtype=wp.vec3)  # w, carried between steps
    carried_next: wp.array(dtype=wp.vec3)  # Eq. 12's output, committed into ``carried`` by the confinement walk
    source_rate: float
    attenuation: float
    strength: float  # k epsilon of Eq. 6
    weight: wp.array(dtype=float)  # the force's rotation-dominance weight chi per particle (confine = "vortex_cores"; else None)


@wp.func
def laplacian_weight(d: wp.vec3, grad: wp.vec3, rho_j: float, p: SphParams) -> float:
    """2 (m/rho_j) (x_ij . grad W_ij) / (|x_ij|^2 + 0.01 H^2): the pair weight of lap(w)."""
    eps = 0.01 * p.support * p.support
    return 2.0 * p.mass / rho_j * wp.dot(d, grad) / (wp.dot(d, d) + eps)


@wp.func
def evolved(sc: ScaleState, i: int, wi: wp.vec3, lap: wp.vec3, nu: float, h: float) -> wp.vec3:
    """One explicit step of Eq. 12 for particle i of scale ``sc``."""
    relax = wp.min(sc.source_rate * h, 1.0)
    w = wi + h * nu * lap + relax * (sc.computed[i] - wi)
    return w * wp.exp(-sc.attenuation * h)
