"""Vorticity confinement (Eq. 6, Steinhoff & Underhill 1994).

    eta_i = sum_j (m / rho_j) (|w_j| - |w_i|) grad W_ij,   N_i = eta_i / |eta_i|,   f_i = k epsilon (N_i x w_i)

For the large scale, N comes from the instant kernels (solver/turbulence/instant_kernels.py).

Where it acts (``turbulence.confine = "vortex_cores"``): the force of each scale is weighted by

    chi = chi_Q chi_nu chi_U,  from that scale's velocity gradient A (omega = curl A):
    chi_Q  = max(0, (|Omega|^2 - |S_dev|^2) / (|Omega|^2 + |S_dev|^2)),  Omega = (A - A^T)/2,  S_dev = (A + A^T)/2 - tr(A)/3 I
    chi_nu = nu_num / (nu_num + nu),  nu_num = c |omega| H^2
    chi_U  = min(1, |omega| l / epsilon)   (``turbulence.rotation_speed_bound``; l = H, or h_L for the large scale)

chi_Q is the rotation dominance (the Q-criterion of Hunt et al. 1988, normalised): 1 in a rigid rotation (a
vortex core), 0 in a plane shear (|Omega| = |S|: a wall layer or a channel, where N x omega would drive the
flow along the wall), in pure strain and where the gradient vanishes. chi_nu is the share of the particle
scale's dissipation that is numerical: the SPH discretisation dissipates like a viscosity c |omega| H^2
(``turbulence.numerical_viscosity`` = c), so where the physical nu dominates at the particle scale (a resolved
laminar flow) the scheme loses next to nothing for the confinement to give back, and where nu << c |omega| H^2
(water at scene scales) chi_nu = 1. chi_U bounds Eq. 6's speed epsilon by the vortex's own rotation speed across the
scale's length, f = k min(epsilon, |omega| l) (N x omega): the force is then never larger, relative to the flow's
inertia u |omega|, than a vortex that turns at epsilon would get. SPH noise in still water turns at about 1 mm/s
(|omega| H), a hundredth of the default epsilon, and is confined in that proportion instead of at full strength.
"""

import warp as wp

from ..model import SphParams
from .normal import curl_of_gradient

MIN_GRADIENT = wp.constant(1.0e-12)  # |eta| below this: no direction, no force


@wp.func
def eta_pair(volume_j: float, magnitude_j: float, magnitude_i: float, grad: wp.vec3) -> wp.vec3:
    """Pair term of eta: V_j (|w_j| - |w_i|) grad W_ij."""
    return (volume_j * (magnitude_j - magnitude_i)) * grad


@wp.func
def confinement_force(strength: float, unit_direction: wp.vec3, w: wp.vec3) -> wp.vec3:
    """f = k epsilon (N x w)."""
    return strength * wp.cross(unit_direction, w)


@wp.func
def rotation_dominance(a: wp.mat33) -> float:
    """chi = max(0, (|Omega|^2 - |S_dev|^2) / (|Omega|^2 + |S_dev|^2)) of a velocity gradient a[p, q] = du_p/dx_q."""
    at = wp.transpose(a)
    omega = 0.5 * (a - at)
    strain = 0.5 * (a + at)
    trace = (strain[0, 0] + strain[1, 1] + strain[2, 2]) / 3.0
    strain = strain - trace * wp.identity(n=3, dtype=float)
    r = wp.ddot(omega, omega)
    q = wp.ddot(strain, strain)
    chi = float(0.0)
    if r + q > 0.0:
        chi = wp.max((r - q) / (r + q), 0.0)
    return chi


@wp.func
def confinement_weight(a: wp.mat33, p: SphParams, numerical_viscosity: float, vorticity_floor: float) -> float:
    """chi = chi_Q chi_nu chi_U of a scale's velocity gradient a (module docstring); chi_nu = 1 without viscosity,
    chi_U = 1 where ``vorticity_floor`` (epsilon / l) is 0."""
    chi = rotation_dominance(a)
    magnitude = wp.length(curl_of_gradient(a))
    if p.viscosity > 0.0:
        nu_num = numerical_viscosity * magnitude * p.support * p.support
        if nu_num > 0.0:
            chi = chi * nu_num / (nu_num + p.viscosity)
        else:
            chi = 0.0
    if vorticity_floor > 0.0:
        chi = chi * wp.min(magnitude / vorticity_floor, 1.0)
    return chi
