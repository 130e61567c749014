"""Velocity at integer time from the leap-frog half steps: linear mean or Hermite (Section 3.2, Appendix B).

Q_H(r) = R^T M_H U^T (Eq. 14) with R = [r^3 r^2 r 1] (Eq. 15),
U = [u_{t-dt/2}, u_{t+dt/2}, dt a_{t-1}, dt a_t] (Eq. 16; the tangents are the
accelerations scaled by the interval, since r runs over one step) and the
basis matrix M_H of Eq. 17. At r = 1/2 the basis weights are (1/2, 1/2, 1/8, -1/8):

    u_t = (u_{t-dt/2} + u_{t+dt/2}) / 2 + dt (a_{t-1} - a_t) / 8

applied only where the linear estimate exceeds the threshold k_u (the paper's
guard against spurious oscillations of slow particles).
"""

import numpy as np
import warp as wp

from ..passes import range_safe

HERMITE_BASIS = np.array([[2, -2, 1, 1], [-3, 3, -2, -1], [0, 0, 1, 0], [1, 0, 0, 0]], dtype=np.float64)  # M_H, Eq. 17


def hermite_weights(r: float) -> np.ndarray:
    """R^T M_H (Eqs. 14-15): weights of (u_{t-1/2}, u_{t+1/2}, dt a_{t-1}, dt a_t)."""
    return np.array([r**3, r**2, r, 1.0]) @ HERMITE_BASIS


HERMITE_TANGENT_WEIGHT = wp.constant(float(hermite_weights(0.5)[2]))  # 1/8: the weight of dt a_{t-1} (and -dt a_t) at r = 1/2


@range_safe
@wp.kernel
def velocity_at_t(
    v_half_prev: wp.array(dtype=wp.vec3),
    v_half: wp.array(dtype=wp.vec3),
    accel_prev: wp.array(dtype=wp.vec3),
    accel: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
    use_hermite: int,
    threshold: float,
    u: wp.array(dtype=wp.vec3),
):
    """u_t from the two half-step velocities (linear), Hermite-corrected where |u_t| > k_u."""
    i = wp.tid()
    lin = 0.5 * (v_half_prev[i] + v_half[i])
    out = lin
    if use_hermite != 0:
        if wp.length(lin) > threshold:
            out = lin + (HERMITE_TANGENT_WEIGHT * dt[0]) * (accel_prev[i] - accel[i])
    u[i] = out
