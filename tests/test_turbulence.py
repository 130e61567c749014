"""The paper's turbulence terms: operators against known answers, switches, and stable runs."""

import functools

import numpy as np
import pytest
import warp as wp
from devices import DEVICE
from test_cli import run_cli

from turbsph.solver.scene import CONVENTIONAL_OVERRIDES, load_scene
from turbsph.solver.simulation import Simulation
from turbsph.solver.turbulence.hermite import HERMITE_BASIS, hermite_weights
from paths import SCENES


def test_hermite_basis_at_half_step():
    # Eq. 14-17 at r = 1/2: u_t = (u- + u+)/2 + dt (a_{t-1} - a_t)/8
    assert np.allclose(hermite_weights(0.5), [0.5, 0.5, 0.125, -0.125])
    assert np.allclose(hermite_weights(0.0), [1, 0, 0, 0]) and np.allclose(hermite_weights(1.0), [0, 1, 0, 0])
    assert HERMITE_BASIS.shape == (4, 4)


def _lattice_scene(extra=()):
    # a periodic block at rest, so the operators see a full, regular neighbourhood
    return load_scene(
        SCENES / "taylor_green_2d.toml",
        ["particles.spacing=0.05", "domain.hi=[1.0,1.0,0.5]", "fluid_blocks.0.hi=[1.0,1.0,0.5]", "initial_flow.amplitude=0.0", *extra],
    )


def _set_velocity(sim, fn):
    x = sim.state.x.numpy()[: sim.state.count].astype(np.float64)
    u = fn(x).astype(np.float32)
    sim.state.u.assign(np.concatenate([u, np.zeros((sim.state.capacity - len(u), 3), np.float32)]))
    return x, u


def _walk(sim, omega_normal=None, tau=None, u_prime=None, omega_small=None):
    """The solver's fused neighbour walk (vorticity_walk) generated with only the curl and/or the SSV part on."""
    from turbsph.solver.neighbors import slot_gradients
    from turbsph.solver.turbulence.vorticity import vorticity_walk

    ssv = tau is not None
    b = sim.boundary
    wp.launch(
        vorticity_walk(False, omega_normal is not None, ssv),
        dim=sim.state.count,
        inputs=[sim.state.x, sim.state.u, sim.state.rho, sim.fluid_nb.lists, b.x, b.psi, b.velocity, b.lists, slot_gradients(), sim.params,
                tau, u_prime, None, omega_normal, omega_small, None, None, 0.0, 0.0],
        device=DEVICE,
    )


def test_sph_curl_of_a_shear_flow_is_exact():
    # u = (S sin(2 pi y), 0, 0): omega_z = -2 pi S cos(2 pi y); interior particles, periodic box
    sim = Simulation(_lattice_scene(), device=DEVICE)
    sim._neighbors()
    sim._density()
    S = 1.0
    x, _ = _set_velocity(sim, lambda x: np.stack([S * np.sin(2 * np.pi * x[:, 1]), 0 * x[:, 0], 0 * x[:, 0]], axis=1))
    omega = wp.zeros(sim.state.capacity, dtype=wp.vec3, device=DEVICE)
    _walk(sim, omega_normal=omega)
    w = omega.numpy()[: sim.state.count]
    exact = -2 * np.pi * S * np.cos(2 * np.pi * x[:, 1])
    err = np.abs(w[:, 2] - exact).max() / (2 * np.pi * S)
    print("curl max relative error", err)
    assert err < 0.05  # kernel smoothing of a wave 20 spacings long
    assert np.abs(w[:, :2]).max() < 1e-3


def test_ssv_tensor_matches_algorithm_1_and_vanishes_for_uniform_flow():
    from turbsph.solver.turbulence.ssv import ssv_filter_velocity

    sim = Simulation(_lattice_scene(), device=DEVICE)
    sim._neighbors()
    sim._density()
    n, cap = sim.state.count, sim.state.capacity
    arrays = {k: wp.zeros(cap, dtype=t, device=DEVICE) for k, t in [("up", wp.vec3), ("tau", wp.mat33), ("w", wp.vec3)]}
    he, alpha = 2 * sim.model.support, 0.4

    def run():
        grid, im = sim.fluid_nb.grid.view, sim.fluid_nb.use_images
        wp.launch(ssv_filter_velocity, n, inputs=[grid, sim.state.x, sim.state.u, sim.params, im, he, alpha, arrays["up"], arrays["tau"]], device=DEVICE)
        _walk(sim, tau=arrays["tau"], u_prime=arrays["up"], omega_small=arrays["w"])
        return {k: v.numpy()[:n] for k, v in arrays.items()}

    _set_velocity(sim, lambda x: np.tile([1.0, 0.5, 0.0], (len(x), 1)))
    r = run()
    assert np.abs(r["up"]).max() < 1e-5 and np.abs(r["tau"]).max() < 1e-4 and np.abs(r["w"]).max() < 1e-4
    x, u = _set_velocity(sim, lambda x: np.stack([np.sin(4 * np.pi * x[:, 1]), 0 * x[:, 0], 0 * x[:, 0]], axis=1))
    r = run()
    # host reference of Algorithm 1 (two filter passes, Eq. 10 with S_ij(h_e)) at a few particles
    L = np.array([1.0, 1.0, 0.5])
    uu = u[:, :, None] * u[:, None, :]
    for i in range(0, n, 97):
        dv = x[i] - x
        dv -= L * np.round(dv / L)
        r2 = (dv**2).sum(axis=1) / he**2
        S = np.where(r2 < 1, (1 - r2) ** 3, 0.0)
        ubar = (1 - alpha) * u[i] + alpha * (S @ u) / S.sum()
        tau = (1 - alpha) * uu[i] + alpha * np.tensordot(S, uu, axes=1) / S.sum() - np.outer(ubar, ubar)
        assert np.allclose(u[i] - r["up"][i], ubar, atol=2e-4) and np.allclose(r["tau"][i], tau, atol=2e-4)  # u_bar = u - u'
    # the filter removes part of the short wave: u' is a fraction of u, tau != 0, omega_S along z
    assert 0.01 < np.abs(r["up"][:, 0]).max() < 0.5
    assert np.abs(r["tau"][:, 0, 0]).max() > 1e-4
    assert np.abs(r["w"][:, 2]).max() > 10 * np.abs(r["w"][:, :2]).max()


def _poly6_transfer(k, radius):
    """Continuous 3D transfer function of S(r; h_e) = (1 - (r/h_e)^2)^3 at wavenumber k: the direct filter's known answer."""
    r = np.linspace(0.0, radius, 4001)
    w = (1 - (r / radius) ** 2) ** 3
    return np.trapezoid(w * np.sinc(k * r / np.pi) * r**2, r) / np.trapezoid(w * r**2, r)


def test_three_pass_filter_keeps_the_direct_filters_u_prime_and_is_its_own_definition():
    """Eq. 10's filter over h_e = 2H computed as three Shepard passes over the H lists with K = (1 - (r/H)^2)^(3/2).

    Known answers on the rest lattice (periodic, H = 2d):
    - uniform flow: u' = 0, tau = 0;
    - u = (sin k y, 0, 0): the amplitude of u' is alpha (1 - T(k)), T the continuous transfer function of S(2H)
      (which the direct walk reproduces to 0.1 %), within 5 % at kH = 0.63, 1.26, 2.51 (measured +4.0, +3.2, +0.4 %;
      lab/ssv_filter.py sweeps every resolved k);
    - at every particle, u' and tau equal a numpy evaluation of the three passes (the weight and the blend as stated).
    Broken on purpose (in solver/turbulence/ssv.py and method.py): two passes of (1 - q^2)^(1/4), whose continuum second
    moment is S's (failed: -11.4 % at kH = 0.63); K's exponent 3 instead of 3/2 (failed: -21 %); the particle's own term
    left out of the second and third passes (failed: +11.4 %)."""
    sim = Simulation(_lattice_scene(["turbulence.small.k=0.05"]), device=DEVICE)  # the default filter: three_pass
    sim._neighbors()
    sim._density()
    n, H, method = sim.state.count, sim.model.support, sim.turbulence
    alpha = method.cfg.small.alpha

    def run():
        method._small_filter()  # the solver's own pass
        return method.u_prime.numpy()[:n].astype(np.float64), method.tau.numpy()[:n].astype(np.float64)

    _set_velocity(sim, lambda x: np.tile([1.0, 0.5, -0.25], (len(x), 1)))
    up, tau = run()
    assert np.abs(up).max() < 1e-5 and np.abs(tau).max() < 1e-5
    for m in (1, 2, 4):
        k = 2 * np.pi * m  # the box is 1 m along y
        x, _ = _set_velocity(sim, lambda x: np.stack([np.sin(k * x[:, 1]), 0 * x[:, 0], 0 * x[:, 0]], axis=1))
        up, tau = run()
        basis = np.sin(k * x[:, 1])
        amplitude = up[:, 0] @ basis / (basis @ basis)
        exact = alpha * (1 - _poly6_transfer(k, 2 * H))
        print(f"kH = {k * H:.2f}: u' amplitude {amplitude:.5f}, Eq. 10 over 2H {exact:.5f} ({100 * (amplitude / exact - 1):+.1f} %)")
        assert abs(amplitude / exact - 1) < 0.05
    # the numpy twin of the three passes, at every particle (the last wave)
    u = _set_velocity(sim, lambda x: np.stack([np.sin(k * x[:, 1]), np.cos(2 * np.pi * x[:, 0]), 0.3 * np.sin(2 * np.pi * (x[:, 0] + x[:, 1]))], axis=1))[1]
    up, tau = run()
    u = u.astype(np.float64)
    L = np.array([1.0, 1.0, 0.5])  # _lattice_scene's periodic box
    d = x[:, None, :] - x[None, :, :]
    d -= L * np.round(d / L)
    q2 = (d**2).sum(-1) / H**2
    K = np.where(q2 < 1.0, np.clip(1.0 - q2, 0.0, None) ** 1.5, 0.0)
    K /= K.sum(axis=1, keepdims=True)
    mean_u, mean_uu = u, u[:, :, None] * u[:, None, :]
    for _ in range(3):
        mean_u, mean_uu = K @ mean_u, np.tensordot(K, mean_uu, axes=1)
    ubar = (1 - alpha) * u + alpha * mean_u
    tau_ref = (1 - alpha) * u[:, :, None] * u[:, None, :] + alpha * mean_uu - ubar[:, :, None] * ubar[:, None, :]
    assert np.abs(up - (u - ubar)).max() < 1e-5 and np.abs(tau - tau_ref).max() < 1e-5


def _run(overrides, frames=4):
    sim = Simulation(load_scene(SCENES / "quick.toml", list(overrides)), device=DEVICE)
    for _ in range(frames):
        sim.advance_frame()
    return sim, sim.frame()


@functools.lru_cache(maxsize=2)
def _plain_frame(frames):
    """quick.toml's plain run to that frame (run once per test process)."""
    return _run([], frames=frames)[1]


def test_all_terms_off_is_the_plain_step(tmp_path):
    """The dam break (full method) with the conventional overrides against the same scene with no turbulence
    table at all: the same passes, no array of the method, bitwise the same frames.

    Broken on purpose: ``TurbulenceMethod.active = True`` whatever the scene says (failed: the method's arrays
    existed), and the default of ``turbulence.hermite`` flipped to true (failed: the plain scene had Hermite on)."""
    import re

    text = (SCENES / "dam_break.toml").read_text()
    plain_text = re.split(r"^\[turbulence", text, flags=re.M)[0]
    plain_file = tmp_path / "dam_break_plain.toml"
    plain_file.write_text(plain_text)
    coarse = ["particles.spacing=0.05"]
    plain = Simulation(load_scene(plain_file, coarse), device=DEVICE)
    assert not plain.scene.turbulence.hermite and plain.scene.turbulence.active_scales() == ()
    twin = Simulation(load_scene(SCENES / "dam_break.toml", [*coarse, *CONVENTIONAL_OVERRIDES]), device=DEVICE)
    assert Simulation(load_scene(SCENES / "dam_break.toml", coarse), device=DEVICE).turbulence.active  # the scene has the method on
    assert [n for n, _ in plain.passes] == [n for n, _ in twin.passes]
    for sim in (plain, twin):
        assert not sim.turbulence.active and not hasattr(sim.turbulence, "accel_ext") and sim.turbulence.scales == {}
    for _ in range(3):
        plain.advance_frame()
        twin.advance_frame()
    fa, fb = plain.frame(), twin.frame()
    assert sorted(fa.point_data) == sorted(fb.point_data) and not any(k.startswith("vorticity") for k in fa.point_data)
    assert np.array_equal(fa.positions, fb.positions)
    for key in fa.point_data:
        assert np.array_equal(fa.point_data[key], fb.point_data[key]), key


@pytest.mark.parametrize(
    "overrides, fields",
    [
        (["turbulence.hermite=true"], []),
        (["turbulence.normal.k=1"], ["vorticity_normal"]),
        (["turbulence.small.k=0.05"], ["vorticity_small"]),
        (["turbulence.hermite=true", "turbulence.normal.k=1", "turbulence.small.k=0.05", "solver.method=wcsph"], ["vorticity_normal", "vorticity_small"]),
    ],
)
def test_each_term_runs_stably_and_writes_its_field(overrides, fields):
    """Four frames of quick.toml (two under WCSPH, whose step is a tenth of PCISPH's) against the plain run's energy."""
    frames = 2 if "solver.method=wcsph" in overrides else 4
    f_plain = _plain_frame(frames)
    sim, f = _run(overrides, frames=frames)
    names = [n for n, _ in sim.passes]
    for field in fields:
        assert field in f.point_data and f"{field}_magnitude" in f.point_data
        assert np.isfinite(f.point_data[field]).all() and f.point_data[f"{field}_magnitude"].max() > 0
    if overrides == ["turbulence.hermite=true"]:
        assert "velocity at t (Hermite)" in names and not any(n.startswith("vorticity") for n in names)
    ke = lambda fr: float((fr.point_data["speed"] ** 2).sum())  # noqa: E731
    # confinement adds energy, but a few percent, not an explosion
    assert ke(f) < 1.5 * ke(f_plain)
    assert f.point_data["speed"].max() < 10.0


@pytest.mark.parametrize("form, min_corr", [("symmetric", 0.75), ("difference", 0.99)])
def test_instant_kernels_large_scale_vorticity_of_a_shear_wave(form, min_corr):
    from turbsph.solver.turbulence.instant_kernels import InstantKernels

    scene = _lattice_scene(["particles.spacing=0.025", "domain.hi=[1.0,1.0,0.25]", "fluid_blocks.0.hi=[1.0,1.0,0.25]"])
    sim = Simulation(scene, device=DEVICE)
    sim._neighbors()
    sim._density()
    cfg = load_scene(SCENES / "quick.toml", ["turbulence.large.kernel_radius_factor=2.0", f"turbulence.large.curl_form={form}"]).turbulence.large
    ik = InstantKernels(params=sim.params, model=sim.model, settings=cfg, capacity=sim.state.capacity, periodic=True, device=DEVICE)
    ik.regenerate(sim.state.x, sim.state.count, seed=3)
    centers = ik.centers_numpy()
    # Poisson-disk kernels: the minimum distance holds, the fluid volume is covered
    dist = np.linalg.norm(centers[:, None, :] - centers[None, :, :], axis=-1) + np.eye(len(centers)) * 1e9
    assert dist.min() >= ik.min_distance * (1 - 1e-5)
    assert len(centers) > 0.3 * 0.25 / ((ik.min_distance / 2) ** 3 * 4.19)
    x, _ = _set_velocity(sim, lambda x: np.stack([np.sin(2 * np.pi * x[:, 1]), 0 * x[:, 0], 0 * x[:, 0]], axis=1))
    n = sim.state.count
    omega = wp.zeros(sim.state.capacity, dtype=wp.vec3, device=DEVICE)
    direction = wp.zeros(sim.state.capacity, dtype=wp.vec3, device=DEVICE)
    ik.compute(sim.state.x, sim.state.u, sim.state.rho, n, omega, direction)
    w = omega.numpy()[:n]
    exact = -2 * np.pi * np.cos(2 * np.pi * x[:, 1])
    corr = np.corrcoef(w[:, 2], exact)[0, 1]
    gain = np.polyfit(exact, w[:, 2], 1)[0]
    print("kernels", len(centers), "corr", corr, "gain", gain)
    assert corr > min_corr  # the large-scale curl follows the analytic vorticity (measured 0.81 symmetric, see docs/method.md)
    assert 0.3 < gain < 1.1  # smoothed by the wide kernels, not amplified


@pytest.mark.parametrize("periodic", [False, True])
def test_the_cpu_paths_of_the_large_scale_equal_cudas(periodic):
    """The CPU's kernel averages (one thread per kernel over the fluid's cell grid) and its walk back to the particles
    (over a cell grid of the kernels) give what CUDA's scatter (one thread per particle with atomics) and hash-grid walk
    give, to float rounding: u_L, rho_L, the centroid offsets and omega_L, N_L and chi at the particles, in a dam break after its
    impact and in a periodic Taylor-Green cell (images across the faces).

    Broken on purpose: the gather's centroid term with the pair vector reversed (offset failed), the kernels' periodic
    images left out of the gather (the periodic case failed on u_L), the rows walk's weight without ``valid`` (omega
    failed)."""
    from turbsph.solver.turbulence.instant_kernels import InstantKernels

    if periodic:
        sim = Simulation(_lattice_scene(["particles.spacing=0.025", "domain.hi=[1.0,1.0,0.25]", "fluid_blocks.0.hi=[1.0,1.0,0.25]"]), device="cpu")
        tau = 2 * np.pi  # a periodic Taylor-Green cell plus a shear across it: vortex cores (chi > 0) and images
        _set_velocity(sim, lambda x: np.stack([np.sin(tau * x[:, 0]) * np.cos(tau * x[:, 1]), -np.cos(tau * x[:, 0]) * np.sin(tau * x[:, 1]),
                                               0.3 * np.cos(tau * x[:, 0])], axis=1))
        sim._neighbors()
        sim._density()
        cfg = load_scene(SCENES / "quick.toml").turbulence.large
    else:
        sim = Simulation(load_scene(SCENES / "dam_break.toml", ["particles.spacing=0.04"]), device="cpu")
        for _ in range(8):
            sim.advance_frame()
        cfg = sim.scene.turbulence.large
    s, n = sim.state, sim.state.count
    kernels = {}
    for name, grid in (("gather", sim.fluid_nb.grid), ("scatter", None)):
        turbulence = load_scene(SCENES / "dam_break.toml").turbulence  # its chi: the numerical viscosity and the speed bound
        ik = InstantKernels(params=sim.params, model=sim.model, settings=cfg, capacity=s.capacity, periodic=periodic, device="cpu", fluid_grid=grid,
                            numerical_viscosity=turbulence.numerical_viscosity, speed_bound=turbulence.epsilon)
        assert (ik.fluid_grid is not None) == (name == "gather") and ik.cells is not None
        if name == "scatter":
            ik.cells = None  # and the walk back to the particles on the hash grid: CUDA's path
        ik.regenerate(s.x, n, seed=5)
        omega = wp.zeros(s.capacity, dtype=wp.vec3, device="cpu")
        direction = wp.zeros(s.capacity, dtype=wp.vec3, device="cpu")
        chi = wp.zeros(s.capacity, dtype=float, device="cpu")
        ik.compute(s.x, s.u, s.rho, n, omega, direction, chi)
        kernels[name] = (ik.u.numpy()[: ik.count], ik.rho.numpy()[: ik.count], ik.offset.numpy()[: ik.count], omega.numpy()[:n],
                         direction.numpy()[:n], chi.numpy()[:n])
    assert len(kernels["gather"][0]) > 20
    speed = np.abs(kernels["scatter"][0]).max()
    assert speed > 0.1
    if periodic:  # the vortex cores' rotation dominance chi reached the particles (the dam break's large scale is all strain at 0.16 s)
        assert np.abs(kernels["scatter"][5]).max() > 0.01
    for (a, b), name, scale in zip(zip(kernels["gather"], kernels["scatter"]), ("u", "rho", "offset", "omega", "direction", "chi"),
                                   (speed, 1000.0, sim.model.spacing, np.abs(kernels["scatter"][3]).max(), 1.0, 1.0)):
        assert np.abs(a - b).max() <= 1e-5 * scale, name


def test_cli_writes_vorticity_fields_and_the_kernel_series(tmp_path):
    from turbsph.vtk_io import read_series

    proc = run_cli("run", SCENES / "quick.toml", "--out", tmp_path / "run", "--frames", "2", "--device", DEVICE, "--quiet",
                   "--set", "turbulence.large.k=1", "--set", "turbulence.normal.k=1", "--set", "turbulence.small.k=0.05",
                   "--set", "turbulence.kernel_output=true", timeout=300)
    assert proc.returncode == 0, proc.stderr
    main = read_series(tmp_path / "run" / "quick.pvd")
    arrays = main.arrays(2)
    for scale in ("large", "normal", "small"):
        assert arrays[f"vorticity_{scale}"].shape == (3360, 3)
        assert np.allclose(np.linalg.norm(arrays[f"vorticity_{scale}"], axis=1), arrays[f"vorticity_{scale}_magnitude"], rtol=1e-5, atol=1e-6)
    kernels = read_series(tmp_path / "run" / "quick_kernels.pvd")
    assert list(kernels.times) == list(main.times[1:])
    k = kernels.arrays(1)
    # the paper's Figure 4 ratio: ~45 particles per instant kernel (33,881 -> 759)
    assert 20 < 3360 / len(k["points"]) < 100
