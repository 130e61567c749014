"""Leap-frog time integration (Section 3.2 of the paper) and the adaptive time step.

State between steps: positions x_t and mid-step velocities u_{t-1/2}.
    u_{t+1/2} = u_{t-1/2} + dt a_t                      (kick)
    x_{t+dt}  = x_t + dt u_{t+1/2}                      (drift)
Velocities at integer times are interpolated. The conventional estimate is
linear, u_t = (u_{t-1/2} + u_{t+1/2}) / 2; the Hermite correction (Eq. 2,
Appendix B) replaces it in :mod:`turbsph.solver.turbulence.hermite` where the scene asks.
Before a_t is known (viscosity needs u_t), u_t is extrapolated from the previous
step: u_t ~ u_{t-1/2} + (dt_prev / 2) a_{t-1}.
"""

import warp as wp

from .kernels import sph_grad_w, sph_w
from .model import SphParams
from .neighbors import NeighborList, pair_vector
from .passes import range_safe

# health flag slots (device int array, read once per frame)
FLAG_NONFINITE = 0
FLAG_OUTSIDE = 1
FLAG_BAD_PARTICLE = 2
FLAG_DT_COLLAPSE = 3
FLAG_NETTED = 4  # particle-steps the wall net stopped (a running count; an error only past HealthCheck's limit)
FLAG_NETTED_PARTICLE = 5  # the largest index the net stopped since the count was last read with events
FLAG_COUNT = 6


@wp.func
def wrap_periodic(xn: wp.vec3, p: SphParams) -> wp.vec3:
    """Bring a position back into [lo, hi) on every periodic axis."""
    for a in range(3):
        if p.periodic[a] > 0.0:
            L = p.domain_size[a]
            c = xn[a] - p.domain_lo[a]
            c = c - L * wp.floor(c / L)
            if c >= L:
                c = c - L
            xn[a] = p.domain_lo[a] + c
    return xn


@range_safe
@wp.kernel
def extrapolate_velocity(
    v_half: wp.array(dtype=wp.vec3),
    accel_prev: wp.array(dtype=wp.vec3),
    dt_prev: wp.array(dtype=float),
    u: wp.array(dtype=wp.vec3),
):
    """u_t ~ u_{t-1/2} + (dt_prev/2) a_{t-1}: the velocity at the current time before a_t exists."""
    i = wp.tid()
    u[i] = v_half[i] + (0.5 * dt_prev[0]) * accel_prev[i]


@range_safe
@wp.kernel
def kick(
    v_half: wp.array(dtype=wp.vec3),
    accel: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
    v_half_prev: wp.array(dtype=wp.vec3),
):
    """u_{t+1/2} = u_{t-1/2} + dt a_t; keeps u_{t-1/2} for the interpolation of u_t."""
    i = wp.tid()
    v = v_half[i]
    v_half_prev[i] = v
    v_half[i] = v + dt[0] * accel[i]


@wp.kernel
def drift(
    x: wp.array(dtype=wp.vec3),
    v_half: wp.array(dtype=wp.vec3),
    accel: wp.array(dtype=wp.vec3),
    accel_prev: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
    p: SphParams,
    flags: wp.array(dtype=wp.int32),
    sim_time: wp.array(dtype=wp.float64),
    step_count: wp.array(dtype=wp.int64),
    frame_end: wp.array(dtype=wp.float64),
    last_step: wp.array(dtype=wp.int32),
):
    """x_{t+dt} = x_t + dt u_{t+1/2}; wrap periodic axes; keep a_t as a_{t-1}; health checks.

    The wall net: a step that would carry a particle past the first wall layer of a closed domain face (half a spacing
    outside it, ``p.wall_net_depth``) further out keeps the particle's old coordinate on that axis and drops its
    velocity into the wall (one already beyond it, put there by shifting, say, is free to move back in); each such
    particle-step is counted (``FLAG_NETTED``), and :class:`~solver.health.HealthCheck` stops the run
    when a frame counts too many. Healthy runs never reach that layer (the walls' pressure holds the fluid within a
    quarter spacing of the face), so there the step is bitwise what it is without the net. Beyond the escape margin a
    particle is not netted: it left the domain, and the run stops."""
    i = wp.tid()
    h = dt[0]
    v = v_half[i]
    xo = x[i]
    xn = wrap_periodic(xo + h * v, p)
    netted = bool(False)
    past_open_face = bool(False)  # on its way out through an outflow face: no net on any axis
    for a in range(3):
        if (xn[a] < p.domain_lo[a] and p.open_lo[a] != 0.0) or (xn[a] > p.domain_hi[a] and p.open_hi[a] != 0.0):
            past_open_face = True
    for a in range(3):
        if p.periodic[a] == 0.0 and not past_open_face:
            lo = p.domain_lo[a] - p.wall_net_depth
            hi = p.domain_hi[a] + p.wall_net_depth
            if p.open_lo[a] == 0.0 and xn[a] < lo and xn[a] < xo[a] and xn[a] >= p.domain_lo[a] - p.escape_margin:
                xn[a] = xo[a]
                v[a] = wp.max(v[a], 0.0)
                netted = True
            if p.open_hi[a] == 0.0 and xn[a] > hi and xn[a] > xo[a] and xn[a] <= p.domain_hi[a] + p.escape_margin:
                xn[a] = xo[a]
                v[a] = wp.min(v[a], 0.0)
                netted = True
    if netted:
        v_half[i] = v
        wp.atomic_add(flags, FLAG_NETTED, 1)
        wp.atomic_max(flags, FLAG_NETTED_PARTICLE, i)
    x[i] = xn
    accel_prev[i] = accel[i]
    s = wp.length(v)
    if not wp.isfinite(s) or not wp.isfinite(xn[0] + xn[1] + xn[2]):
        wp.atomic_add(flags, FLAG_NONFINITE, 1)
        wp.atomic_max(flags, FLAG_BAD_PARTICLE, i)
    else:
        out = bool(False)
        for a in range(3):
            if p.periodic[a] == 0.0:
                if xn[a] < p.domain_lo[a] - p.escape_margin and p.open_lo[a] == 0.0:
                    out = True
                if xn[a] > p.domain_hi[a] + p.escape_margin and p.open_hi[a] == 0.0:
                    out = True
        if out and not past_open_face:  # past an outflow face it is on its way out, whatever the other axes say
            wp.atomic_add(flags, FLAG_OUTSIDE, 1)
            wp.atomic_max(flags, FLAG_BAD_PARTICLE, i)
    if i == 0:
        if last_step[0] != 0:
            sim_time[0] = frame_end[0]  # land exactly on the frame time
        else:
            sim_time[0] = sim_time[0] + wp.float64(h)
        step_count[0] = step_count[0] + wp.int64(1)


@wp.struct
class StepControl:
    cfl: float
    max_dt: float
    min_dt: float
    sound_speed: float  # 0 for incompressible solvers
    speed_floor: float  # expected flow speed scale (free fall from the highest fluid) [m/s]
    viscosity: float  # largest kinematic viscosity [m^2/s]


@wp.kernel
def choose_time_step(
    ctl: StepControl,
    p: SphParams,
    frame_end: wp.array(dtype=wp.float64),
    sim_time: wp.array(dtype=wp.float64),
    max_speed: wp.array(dtype=float),
    max_accel: wp.array(dtype=float),
    dt: wp.array(dtype=float),
    dt_prev: wp.array(dtype=float),
    flags: wp.array(dtype=wp.int32),
    last_step: wp.array(dtype=wp.int32),
):
    """dt = min(CFL d/max(c + v_max, v_ref), 0.25 sqrt(d/a_max), 0.05 d^2/nu, max_dt), fitted to the frame end.

    The viscous factor 0.05 is measured: plane Poiseuille flow went unstable at
    0.07-0.08 d^2/nu (the classic 0.125 assumes an implicit or exact Laplacian).

    v_ref, the free-fall speed of the scene, keeps incompressible solvers (c = 0)
    from taking steps that only a still fluid allows (PCISPH diverges at rest
    when dt is not tied to the spacing). One thread; reads the maxima the previous step recorded and resets them.
    The last steps of a frame are evened out so that no sliver step remains; past the frame end (steps taken with
    :meth:`Simulation.step` after a frame) the step is not clamped.
    """
    d = p.spacing
    h = ctl.max_dt
    vmax = max_speed[0]
    signal = wp.max(vmax + ctl.sound_speed, ctl.speed_floor)
    if signal > 0.0:
        h = wp.min(h, ctl.cfl * d / signal)
    amax = max_accel[0]
    if amax > 0.0:
        h = wp.min(h, 0.25 * wp.sqrt(d / amax))
    if ctl.viscosity > 0.0:
        h = wp.min(h, 0.05 * d * d / ctl.viscosity)
    remaining = float(frame_end[0] - sim_time[0])
    if h < ctl.min_dt and (remaining > ctl.min_dt or remaining <= 0.0):  # past the frame end: a free step, checked too
        flags[FLAG_DT_COLLAPSE] = 1
    last_step[0] = 0
    if remaining <= 0.0:
        pass  # a step past the frame end (Simulation.step() called on after a frame): a free step, no clamp
    elif remaining <= h * 1.000001:
        h = remaining
        last_step[0] = 1
    elif remaining < 2.0 * h:
        h = 0.5 * remaining
    dt_prev[0] = dt[0]
    dt[0] = h
    max_speed[0] = 0.0
    max_accel[0] = 0.0


@range_safe
@wp.kernel
def particle_shift(
    x: wp.array(dtype=wp.vec3),
    fluid: NeighborList,
    p: SphParams,
    coeff: float,
    shift: wp.array(dtype=wp.vec3),
):
    """Particle shifting (Lind et al. 2012, with the Monaghan 2000 anti-clustering term):
    dx_i = -coeff H^2 sum_j (m/rho0) (1 + 0.2 (W_ij/W(d))^4) grad W_ij, capped at 0.1 d.
    Keeps the particle distribution regular in flows without a free surface (Taylor-Green)."""
    i = wp.tid()
    xi = x[i]
    g = wp.vec3(0.0)
    vol = p.mass / p.rest_density
    k = int(0)
    k_end = fluid.count[i]
    while k < k_end:  # not range(): Warp's CPU code for a run-time range is slower (solver/cell_grid.py)
        j = fluid.index[i, k]
        if j != i:
            d = pair_vector(xi, x[j], p)
            fw = sph_w(wp.length(d), p.support, p.kernel) / p.tensile_w_ref
            g += vol * (1.0 + 0.2 * fw * fw * fw * fw) * sph_grad_w(d, p.support, p.kernel)
        k += 1
    s = -coeff * p.support * p.support * g
    cap = 0.1 * p.spacing
    ls = wp.length(s)
    if ls > cap:
        s = s * (cap / ls)
    shift[i] = s


@range_safe
@wp.kernel
def apply_shift(x: wp.array(dtype=wp.vec3), shift: wp.array(dtype=wp.vec3), p: SphParams):
    i = wp.tid()
    x[i] = wrap_periodic(x[i] + shift[i], p)


# ---------------------------------------------------------------------------
# device-side loop control (the CUDA-graph path: a frame is one graph launch)
# ---------------------------------------------------------------------------


@wp.kernel
def frame_loop_start(
    sim_time: wp.array(dtype=wp.float64),
    frame_end: wp.array(dtype=wp.float64),
    step_count: wp.array(dtype=wp.int64),
    frame_first_step: wp.array(dtype=wp.int64),
    keep_stepping: wp.array(dtype=wp.int32),
):
    """Before a frame's step loop: remember the step count; step only if the frame time is still ahead."""
    frame_first_step[0] = step_count[0]
    keep_stepping[0] = wp.where(sim_time[0] < frame_end[0], 1, 0)


@wp.kernel
def frame_loop_continue(
    last_step: wp.array(dtype=wp.int32),
    flags: wp.array(dtype=wp.int32),
    fluid_overflow: wp.array(dtype=wp.int32),
    boundary_overflow: wp.array(dtype=wp.int32),
    wall_overflow: wp.array(dtype=wp.int32),
    step_count: wp.array(dtype=wp.int64),
    frame_first_step: wp.array(dtype=wp.int64),
    max_steps: wp.int64,
    keep_stepping: wp.array(dtype=wp.int32),
):
    """After a step: go on unless the frame time was reached, the health flags fired, or the step guard ran out.

    The host's health check after the graph reads the same flags and raises the one-line message;
    the guard (``max_steps`` per frame, from ``solver.min_dt``) keeps a collapsed step from looping forever.
    """
    go = 1
    if last_step[0] != 0:
        go = 0
    if flags[FLAG_NONFINITE] != 0 or flags[FLAG_OUTSIDE] != 0 or flags[FLAG_DT_COLLAPSE] != 0:
        go = 0
    if fluid_overflow[0] != 0 or boundary_overflow[0] != 0 or wall_overflow[0] != 0:
        go = 0
    if step_count[0] - frame_first_step[0] >= max_steps:
        flags[FLAG_DT_COLLAPSE] = 1
        go = 0
    keep_stepping[0] = go
