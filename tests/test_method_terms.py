"""The method's terms one by one against known answers: the Hermite kernel (Eq. 2), Eq. 12's decay,
Eq. 6's sign and direction on a vortex patch, and div tau (Eq. 13) of an analytic stress.

Each runs the solver's own kernel or pass on prepared fields (no recorded output).
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp

from paths import SCENES
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
from turbsph.solver.turbulence.hermite import velocity_at_t

BLOCK = ["gravity=[0,0,0]", "particles.spacing=0.04", "domain.walls=false", "domain.hi=[1.0,1.0,1.0]",
         "fluid_blocks.0.lo=[0.1,0.1,0.1]", "fluid_blocks.0.hi=[0.9,0.9,0.9]", "turbulence.epsilon=0.1"]


@pytest.mark.parametrize("speed, gravity, t, hermite_applies", [(2.0, -9.81, 0.3, True), (0.01, 0.0, 0.05, False)], ids=["above k_u", "below k_u"])
def test_hermite_u_t_is_exact_for_a_linearly_growing_acceleration(speed, gravity, t, hermite_applies):
    """a(t) = a0 + j t, the half steps exact: the linear mean is off by j dt^2 / 8, the Hermite u_t (Eq. 2) is exact.

    Below k_u (the paper's guard) the linear mean is kept. Broken on purpose: the tangent weight 1/8 -> 1/4 in the
    kernel (above k_u failed: error j dt^2 / 8 the other way)."""
    dt, j = 0.01, np.array([3.0, -1.0, 2.0])
    a0 = np.array([0.0, 0.0, gravity])
    u0 = np.array([speed, 0.0, 0.0])

    def u(time):
        return u0 + a0 * time + 0.5 * j * time**2

    def a(time):
        return a0 + j * time

    arrays = [np.array([u(t - dt / 2)]), np.array([u(t + dt / 2)]), np.array([a(t - dt)]), np.array([a(t)])]
    dev = "cpu"
    vin = [wp.array(x.astype(np.float32), dtype=wp.vec3, device=dev) for x in arrays]
    out = wp.zeros(1, dtype=wp.vec3, device=dev)
    threshold = 0.05
    wp.launch(velocity_at_t, 1, inputs=[*vin, wp.array([dt], dtype=float, device=dev), 1, threshold, out], device=dev)
    got = out.numpy()[0].astype(np.float64)
    linear = 0.5 * (arrays[0][0] + arrays[1][0])
    assert (np.linalg.norm(linear) > threshold) == hermite_applies
    assert np.allclose(linear - u(t), j * dt**2 / 8, atol=1e-12)  # the linear mean's known error
    if hermite_applies:
        assert np.abs(got - u(t)).max() < 2e-6  # float32 rounding of O(1) values
        assert np.abs(got - linear).max() > 10 * 2e-6
    else:
        assert np.abs(got - linear).max() < 1e-7


FRAME_METHOD = ["turbulence.hermite=true", "turbulence.normal.k=1", "turbulence.large.k=0", "turbulence.small.k=0", "solver.sort_every=0"]


def test_a_frame_holds_the_hermite_u_t_of_the_step_from_its_time():
    """A frame is taken between the halves of the step from T: its velocity is Eq. 2's u_T from u_{T -+ 1/2} and
    a_{T-dt}, a_T (where the linear mean exceeds k_u), its positions x_T, and it differs from the linear estimate
    u_{T-1/2} + dt/2 a_{T-dt} (which frames carried before). Broken on purpose: the snapshot's u_t extrapolation run
    at every frame (the Hermite check failed by 0.05 m/s)."""
    # Hermite alone and no viscosity: nothing else changes u_{T+1/2} after u_T is formed (Eq. 6 and, with Hermite on,
    # the viscosity add their increments to it afterwards)
    hermite_only = [*FRAME_METHOD, "turbulence.normal.k=0", "fluid.viscosity=0", "boundary.viscosity=0"]
    sim = Simulation(load_scene(SCENES / "quick.toml", hermite_only), device="cpu")
    sim.advance_frame()
    assert sim.mid_step
    f = sim.frame()
    s, n = sim.state, sim.particle_count
    v_minus, v_plus = s.v_half_prev.numpy()[:n].astype(np.float64), s.v_half.numpy()[:n].astype(np.float64)
    a_prev, a_now = s.accel_prev.numpy()[:n].astype(np.float64), s.accel.numpy()[:n].astype(np.float64)
    dt, dt_prev = float(s.dt.numpy()[0]), float(s.dt_prev.numpy()[0])
    linear = 0.5 * (v_minus + v_plus)
    above = np.linalg.norm(linear, axis=1) > sim.scene.turbulence.hermite_threshold
    hermite = np.where(above[:, None], linear + dt / 8 * (a_prev - a_now), linear)
    assert above.mean() > 0.5
    assert np.abs(f.point_data["velocity"] - hermite).max() < 1e-5  # float32 rounding of speeds ~1 m/s
    assert np.array_equal(f.positions, s.x.numpy()[:n]) and f.time == sim.time == pytest.approx(sim.scene.output.frame_dt)
    extrapolated = v_minus + 0.5 * dt_prev * a_prev
    assert np.abs(f.point_data["velocity"] - extrapolated).max() > 1e-3


def test_frames_taken_between_half_steps_leave_the_trajectory_of_whole_steps():
    """Frames every 0.02 s against whole steps to the same times (step(), frame end set by hand): the positions are
    bitwise the same. Broken on purpose: advance_frame dropping the pending second half instead of running it
    (frame 2 differed)."""
    scene = load_scene(SCENES / "quick.toml", FRAME_METHOD)
    framed = Simulation(scene, device="cpu")
    whole = Simulation(scene, device="cpu")
    for index in range(3):
        framed.advance_frame()
        x_framed = framed.frame().positions
        whole.state.frame_end.assign(np.array([(index + 1) * scene.output.frame_dt], dtype=np.float64))
        whole.turbulence.start_frame(index)
        while whole.time < (index + 1) * scene.output.frame_dt:
            whole.step()
        assert not whole.mid_step and whole.step_count == framed.step_count
        assert np.array_equal(x_framed, whole.state.x.numpy()[: whole.particle_count]), index


def _sim(extra):
    return Simulation(load_scene(SCENES / "quick.toml", [*BLOCK, *extra]), device="cpu")


def _assign(array, values, capacity):
    pad = np.zeros((capacity,) + values.shape[1:], dtype=np.float32)
    pad[: len(values)] = values
    array.assign(pad)


@pytest.mark.parametrize("viscosity", [0.0, 1.0e-3])
def test_eq12_relaxes_and_attenuates_a_uniform_carried_vorticity_at_the_stated_rates(viscosity):
    """w uniform, omega_computed = 0: one step gives w (1 - r dt) exp(-a dt) (the Laplacian of a uniform field is 0).

    Broken on purpose: exp(-attenuation dt) -> exp(-attenuation dt / 2) in evolution.py (both cases failed)."""
    sim = _sim(["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.small.k=0", "turbulence.normal.k=1",
                "turbulence.normal.source_rate=20", "turbulence.normal.attenuation=5", f"fluid.viscosity={viscosity}"])
    s, n, cap = sim.state, sim.particle_count, sim.capacity
    dt = 2.0e-3
    s.dt.assign(np.array([dt], np.float32))
    scale = sim.turbulence.scales["normal"]
    w0 = np.array([0.0, 0.0, 3.0])
    _assign(scale.carried, np.tile(w0, (n, 1)), cap)
    scale.computed.zero_()
    dict(sim.passes)["vorticity evolution (Eq. 12)"]()
    got = scale.carried_next.numpy()[:n]
    expected = w0 * (1.0 - 20.0 * dt) * np.exp(-5.0 * dt)
    assert np.abs(got - expected).max() < 1e-5 * np.linalg.norm(w0)


@pytest.mark.parametrize("confine, chi", [("everywhere", 1.0), ("vortex_cores", 0.37)])
def test_eq6_confinement_spins_a_vortex_patch_up_along_its_own_rotation(confine, chi):
    """A Gaussian vortex tube of carried vorticity w = (0, 0, W exp(-r^2 / R^2)), r the distance from the z axis through
    the block's centre: eta points to the axis, N x w along +theta = z x r_hat, |f| = chi k eps |w| (N is a unit vector):
    the force turns the water the way it already turns. Under ``confine = "vortex_cores"`` the scale's weight chi is
    laid on the particles (its known answers: tests/test_vorticity_known_answers.py).

    Broken on purpose: N = -eta / |eta| in confinement.py (the direction test failed: cosine -1); the weight left out of
    the normal scale's force in vorticity.py (the vortex_cores case failed: |f| 2.7x too large)."""
    k, eps = 1.0, 0.1
    sim = _sim(["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.small.k=0", f"turbulence.normal.k={k}",
                f'turbulence.confine="{confine}"'])
    s, n, cap = sim.state, sim.particle_count, sim.capacity
    x = s.x.numpy()[:n].astype(np.float64)
    axis = np.array([0.5, 0.5, 0.0])
    rvec = x - axis
    rvec[:, 2] = 0.0
    r = np.linalg.norm(rvec, axis=1)
    R, W = 0.15, 4.0
    w = np.zeros((n, 3))
    w[:, 2] = W * np.exp(-((r / R) ** 2))
    scale = sim.turbulence.scales["normal"]
    _assign(scale.carried_next, w, cap)
    if scale.weight is not None:
        _assign(scale.weight, np.full(n, chi), cap)
    sim.turbulence.accel_ext.zero_()
    dict(sim.passes)["vorticity confinement (Eq. 6)"]()
    f = sim.turbulence.accel_ext.numpy()[:n].astype(np.float64)
    # the flank of the patch, away from the axis and from the block's surface
    h = sim.model.support
    inside = np.all((x > 0.1 + h) & (x < 0.9 - h), axis=1)
    flank = inside & (r > 0.5 * R) & (r < 1.5 * R)
    assert flank.sum() > 50
    theta = np.cross(np.array([0.0, 0.0, 1.0]), rvec[flank] / r[flank, None])  # counter-clockwise about +z
    fl = f[flank]
    cosine = (fl * theta).sum(axis=1) / (np.linalg.norm(fl, axis=1) * np.linalg.norm(theta, axis=1))
    assert cosine.min() > 0.99
    assert np.allclose(np.linalg.norm(fl, axis=1), chi * k * eps * w[flank, 2], rtol=1e-4)


def test_div_tau_of_an_analytic_stress():
    """tau_xy = tau_yx = A sin(q y): div tau = (A q cos(q y), 0, 0) (Eq. 13, row-wise). Read through Eq. 11 with
    u' a rigid rotation of rate Om (curl u' = 2 Om z): omega_S = |div tau| 2 Om z, interior particles.

    Broken on purpose: the divergence's pair term halved (failed: 50 % error); its sign is invisible here (|div tau|)."""
    sim = _sim(["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0.05"])
    s, n, cap = sim.state, sim.particle_count, sim.capacity
    x = s.x.numpy()[:n].astype(np.float64)
    A, q, Om = 0.2, 2 * np.pi / 0.8, 1.5
    tau = np.zeros((n, 3, 3))
    tau[:, 0, 1] = tau[:, 1, 0] = A * np.sin(q * x[:, 1])
    centre = np.array([0.5, 0.5, 0.5])
    u_prime = np.cross(np.array([0.0, 0.0, Om]), x - centre)
    t = sim.turbulence
    _assign(t.tau, tau, cap)
    _assign(t.u_prime, u_prime, cap)
    dict(sim.passes)["neighbour walk: viscosity at t, SPH curl, div tau"]()
    omega_s = t.scales["small"].computed.numpy()[:n].astype(np.float64)
    h = sim.model.support
    interior = np.all((x > 0.1 + h) & (x < 0.9 - h), axis=1)
    exact = A * q * np.abs(np.cos(q * x[interior, 1])) * 2 * Om
    got = omega_s[interior, 2]
    assert np.abs(omega_s[interior, :2]).max() < 1e-3 * exact.max()
    err = np.abs(got - exact).max() / exact.max()
    print("div tau relative error", err)
    assert err < 0.03  # the SPH gradient of a wave 20 spacings long
