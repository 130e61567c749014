"""PCISPH (Solenthaler & Pajarola 2009): predict positions, correct pressure, until compression < eta.

Per iteration (Algorithm 1 of that paper):
    x*_i = x_i + dt (u_i^{t-1/2} + dt (a_i^np + a_i^p))
    rho*_i = density at x*           (fluid and boundary neighbours of this step)
    p_i += delta (rho*_i - rho0),    delta = rho0^2 / (2 m^2 dt^2 sum |grad W|^2)   (Eq. 8 there)
    a_i^p = pressure gradient of p with rho*  (Eq. 5 there), at the step's positions x_i
The solve stops after ``min_iterations`` once the mean compression
sum_i max(rho*_i - rho0, 0) / (n rho0) is below ``max_density_error``.
"""

import warp as wp

from ..density import density_at
from ..model import SphParams
from ..neighbors import NeighborList


@wp.kernel
def predict_positions(
    x: wp.array(dtype=wp.vec3),
    v_half: wp.array(dtype=wp.vec3),
    accel_np: wp.array(dtype=wp.vec3),
    accel_p: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
    x_pred: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    h = dt[0]
    x_pred[i] = x[i] + h * (v_half[i] + h * (accel_np[i] + accel_p[i]))


@wp.kernel
def correct_pressure(
    x_pred: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    bx: wp.array(dtype=wp.vec3),
    bpsi: wp.array(dtype=float),
    bnd: NeighborList,
    p: SphParams,
    delta_dt2: float,
    dt: wp.array(dtype=float),
    clamp_negative: int,
    rho_pred: wp.array(dtype=float),
    pressure: wp.array(dtype=float),
):
    """rho*, then p += delta (rho* - rho0).

    The convergence measure over rho* is a separate reduction (solver/reductions.py
    ``compression_stats``): one atomic per particle here serialised on one address.
    """
    i = wp.tid()
    rho = density_at(i, x_pred[i], x_pred, fluid, bx, bpsi, bnd, p)
    rho_pred[i] = wp.max(rho, 0.5 * p.rest_density)
    err = rho - p.rest_density
    h = dt[0]
    pr = pressure[i] + (delta_dt2 / (h * h)) * err
    if clamp_negative != 0:
        pr = wp.max(pr, 0.0)
    pressure[i] = pr


@wp.kernel
def add_arrays(a: wp.array(dtype=wp.vec3), b: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[i] = a[i] + b[i]


@wp.kernel
def pcisph_loop_start(iteration: wp.array(dtype=wp.int32), keep_iterating: wp.array(dtype=wp.int32)):
    """Before the PCISPH iterations of a step (device-side loop of the CUDA-graph path)."""
    iteration[0] = 0
    keep_iterating[0] = 1


@wp.kernel
def pcisph_loop_continue(
    error_stats: wp.array(dtype=float),
    n: int,
    min_iterations: int,
    max_iterations: int,
    max_mean_error: float,
    max_peak_error: float,
    iteration: wp.array(dtype=wp.int32),
    totals: wp.array(dtype=float),
    keep_iterating: wp.array(dtype=wp.int32),
):
    """After one PCISPH iteration: the host loop's convergence test, on the device.

    Stops after ``max_iterations``, or from ``min_iterations`` on once the mean compression is below
    ``max_mean_error`` and the peak below ``max_peak_error``. ``totals`` accumulates
    [iterations, largest final mean error, last iterations, last mean error, last peak error].
    """
    it = iteration[0] + 1
    iteration[0] = it
    mean = error_stats[0] / float(wp.max(n, 1))
    peak = error_stats[1]
    go = 1
    if it >= max_iterations:
        go = 0
    if it >= min_iterations and mean < max_mean_error and peak < max_peak_error:
        go = 0
    totals[0] = totals[0] + 1.0
    if go == 0:
        totals[1] = wp.max(totals[1], mean)
        totals[2] = float(it)
        totals[3] = mean
        totals[4] = peak
    keep_iterating[0] = go
