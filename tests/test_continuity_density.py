"""WCSPH on the continuity density: the hydrostatic start, the rate, the delta-SPH diffusion, still water.

Known answers:
- the start: rho from the Tait equation of rho0 g (H - y) gives back p = rho0 g (H - y) exactly at frame 0;
- next to walls the rate without diffusion is 1/M times the time derivative of the density summation (walls included;
  M = 0.950 for the default Wendland C2, 1.020 for the cubic spline: the rest lattice's gradient moment, which WCSPH's
  pressure force divides by too), checked against a central difference of the summation along a smooth velocity field;
  away from walls its kernel gradient is renormalised (A_i^-1), exact for linear velocities on a jittered lattice;
- the diffusion with the hydrostatic correction (Fourtakas et al. 2019) leaves the hydrostatic density alone in the
  bulk, where Molteni & Colagrossi's form without it diffuses it away at O(delta h c0 rho0 g / c0^2 / d);
- the still tank with water's viscosity stays at rest and hydrostatic for 0.3 s: measured 2.0 mm/s and 0.06 % (Wendland
  C2; 2.3 mm/s and 0.42 % with the cubic spline), bounded at the issue's speed target, 5 mm/s, and at 0.5 % (the start is in balance: lattice-volume walls, the lattice compressed to
  the start density, the pressure force divided by the lattice's gradient moment; what is left is the column's
  first acoustic mode, about +-1 %, which the density diffusion damps).

Broken on purpose to see them fail: the start from the summed density (frame-0 pressure off by 3.7 kPa, 95 % of
rho0 g H, at the surface: the start test failed); the wall sum left out of the rate
(error 5.8x the rate's scale next to the walls: the rate test failed); the hydrostatic term's sign flipped (bulk
diffusion rate 2x Molteni's: the diffusion test failed); ``solver.wcsph.density=summation`` (the still tank read 56 %
pressure error and 190 mm/s at 0.3 s) and ``boundary.wall_volume=akinci`` (5.4 mm/s, 3.4 %; both measured with the
cubic spline): the still test failed.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from devices import DEVICE
from paths import SCENES
from turbsph.solver.density import ContinuityParams, continuity_density_rate
from turbsph.solver.initial_state import hydrostatic_compression, hydrostatic_density
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

WATER = ["fluid.viscosity=1e-6", "boundary.viscosity=1e-6"]
G = 9.81


def tank(extra=()) -> Simulation:
    coarse = ["particles.spacing=0.04", "domain.hi=[0.4, 0.6, 0.2]", "fluid_blocks.0.hi=[0.4, 0.4, 0.2]"]
    return Simulation(load_scene(SCENES / "hydrostatic.toml", [*coarse, *WATER, *extra]), device=DEVICE)


def bulk_pressure_error(x, p, d, rho0) -> float:
    top = np.sort(x[:, 1])[-max(1, len(x) // 20):].mean() + 0.5 * d
    bulk = (x[:, 1] > 2 * d) & (x[:, 1] < top - 2 * d)
    return float(np.abs(p[bulk] - rho0 * G * (top - x[bulk, 1])).mean() / (rho0 * G * top))


def test_hydrostatic_density_is_the_tait_density_of_the_depth():
    """Two columns of a lattice, the second half as deep: each particle gets rho0 (1 + rho0 g depth / B)^(1/7)."""
    d, rho0, B = 0.1, 1000.0, 1.0e5
    x = np.array([[0.05, 0.05 + d * k, 0.05] for k in range(10)] + [[0.15, 0.05 + d * k, 0.05] for k in range(5)])
    rho = hydrostatic_density(x, (0.0, -G, 0.0), d, rho0, B, 7.0)
    depth = np.where(x[:, 0] < 0.1, 1.0, 0.5) - x[:, 1]
    np.testing.assert_allclose(rho, rho0 * (1 + rho0 * G * depth / B) ** (1 / 7), rtol=1e-12)
    assert np.all(hydrostatic_density(x, (0.0, 0.0, 0.0), d, rho0, B, 7.0) == rho0)


def test_the_start_lattice_is_compressed_to_its_density():
    """Each gap of a column, from one spacing below its lowest particle, shrinks by rho0 / rho of its mid-depth (so the
    volumes m / rho fill the column), and the lowest particle keeps its distance d rho0/rho to the floor's wall layer.
    Broken on purpose: the gap below the lowest particle left out (the floor-gap assertion failed)."""
    d, rho0, B = 0.1, 1000.0, 2.0e4
    x = np.array([[0.05, 0.05 + d * k, 0.05] for k in range(10)])
    y = hydrostatic_compression(x, (0.0, -G, 0.0), d, rho0, B, 7.0)[:, 1]
    rho = hydrostatic_density(x, (0.0, -G, 0.0), d, rho0, B, 7.0)
    np.testing.assert_allclose(np.diff(y), d * 2 * rho0 / (rho[1:] + rho[:-1]), rtol=1e-12)
    np.testing.assert_allclose(y[0] - (0.05 - d), d * rho0 / rho[0], rtol=1e-12)
    settle = x[-1, 1] - y[-1]  # the 1 m column under its own weight: about rho0 g H^2 / (2 gamma B) = 35 mm at c = 12 m/s
    assert abs(settle / (rho0 * G / (2 * 7.0 * B)) - 1.0) < 0.15, settle
    np.testing.assert_array_equal(hydrostatic_compression(x, (0.0, 0.0, 0.0), d, rho0, B, 7.0), x)


def test_frame_zero_pressure_is_hydrostatic():
    sim = tank()
    x, p = sim.state.x.numpy()[: sim.particle_count], sim.state.pressure.numpy()[: sim.particle_count]
    top = x[:, 1].max() + 0.5 * sim.model.spacing
    expected = sim.model.rest_density * G * (top - x[:, 1])
    assert np.abs(p - expected).max() < 1e-3 * sim.model.rest_density * G * top


def _rate(sim, v, diffusion: float, stiffness: float | None = None, renormalise: int = 1) -> np.ndarray:
    s, b, n = sim.state, sim.boundary, sim.particle_count
    vel = np.zeros((s.capacity, 3), dtype=np.float32)
    vel[:n] = v
    cp = ContinuityParams()
    cp.diffusion = diffusion
    cp.stiffness = sim.pressure.tait.stiffness if stiffness is None else stiffness
    cp.inverse_exponent = 1.0 / 7.0
    cp.renormalise = renormalise
    rate = wp.zeros(s.capacity, dtype=float, device=s.device)
    sim.launch(continuity_density_rate, n, [s.x, wp.array(vel, dtype=wp.vec3, device=s.device), s.rho, sim.fluid_nb.lists, b.x, b.psi,
                                            b.lists, sim.params, cp, rate])
    return rate.numpy()[:n].astype(np.float64)


def test_rate_is_the_time_derivative_of_the_summation():
    """d rho/dt with delta = 0 against (rho_sum(x + e v) - rho_sum(x - e v)) / 2e / M, on a jittered tank lattice (walls included)."""
    sim = tank()
    s, n, d = sim.state, sim.particle_count, sim.model.spacing
    rng = np.random.default_rng(3)
    x0 = s.x.numpy().astype(np.float64)
    x0[:n] += rng.uniform(-0.1 * d, 0.1 * d, size=(n, 3))
    v = np.stack([np.sin(7 * x0[:n, 1]), np.cos(5 * x0[:n, 0]), 0.3 * np.sin(9 * x0[:n, 0] + 4 * x0[:n, 1])], axis=1)
    s.x.assign(x0.astype(np.float32))
    sim._neighbors()
    rate = _rate(sim, v, 0.0)

    def summed(shift):
        xs = x0.copy()
        xs[:n] += shift * v
        s.x.assign(xs.astype(np.float32))
        sim._density()
        return s.rho.numpy()[:n].astype(np.float64)

    e = 1e-3 * d
    fd = (summed(e) - summed(-e)) / (2 * e)
    scale = np.abs(fd).mean()
    assert scale > 10.0  # the field does compress the lattice [kg/m^3/s]
    assert abs(sim.model.gradient_moment - 0.950) < 1e-3  # Wendland C2 at H = 2d (the cubic spline: 1.020)
    near_wall = sim.boundary.lists.count.numpy()[:n] > 0  # the rest lattice's 1/M there (a truncated support)
    assert near_wall.sum() > 50
    assert np.abs(rate - sim.model.gradient_scale * fd)[near_wall].max() < 0.02 * scale


def test_rate_is_exact_for_linear_velocities_on_a_jittered_lattice():
    """Away from walls the rate's kernel gradient is renormalised by A_i^-1, A_i = -sum_j V_j grad W_ij (x) x_ij (M I on the
    rest lattice): with a uniform density the rate is -rho0 tr(G) exactly for u = G x on any arrangement, so a solenoidal
    flow straining the lattice adds no density (the 3D vortex's carried density had risen 2.9 %, cpu/tgv3d_density.json).

    Broken on purpose: the scalar 1/M in place of A^-1 (the tree before: the solenoidal field's rate up to 84 kg/m^3/s,
    0.17 rho0 |G|, on this lattice: failed; ``rate_gradient = "lattice"`` is that form, checked to stay inexact here)."""
    sim = tank()
    s, n, d, rho0 = sim.state, sim.particle_count, sim.model.spacing, sim.model.rest_density
    rng = np.random.default_rng(5)
    x0 = s.x.numpy().astype(np.float64)
    x0[:n] += rng.uniform(-0.15 * d, 0.15 * d, size=(n, 3))
    s.x.assign(x0.astype(np.float32))
    sim._neighbors()
    rho = np.full(s.capacity, rho0, dtype=np.float32)
    s.rho.assign(rho)
    H = sim.model.support
    interior = (sim.boundary.lists.count.numpy()[:n] == 0) & (x0[:n, 1] < 0.4 - 1.5 * H)  # no wall neighbour, below the free surface
    assert interior.sum() > 20
    solenoidal = np.array([[0.3, 0.5, 0.0], [-0.2, -0.3, 0.0], [0.1, 0.2, 0.0]])  # no z dependence: z is periodic
    for G in (solenoidal, np.diag([0.25, 0.25, 0.0])):
        rate = _rate(sim, x0[:n] @ G.T, 0.0)
        expected = -rho0 * np.trace(G)
        print("tr G", np.trace(G), "rate", rate[interior].min(), rate[interior].max(), "expected", expected)
        assert np.abs(rate[interior] - expected).max() < 1e-3 * rho0 * np.abs(G).max()
    lattice = _rate(sim, x0[:n] @ solenoidal.T, 0.0, renormalise=0)  # rate_gradient = "lattice": 1/M, not exact here
    assert np.abs(lattice[interior]).max() > 0.05 * rho0 * np.abs(solenoidal).max()


def test_diffusion_keeps_the_hydrostatic_density():
    """At rest on the hydrostatic start the corrected diffusion is ~0 in the bulk; Molteni's form (C_B -> inf) is not."""
    sim = tank()
    n, d = sim.particle_count, sim.model.spacing
    x = sim.state.x.numpy()[:n]
    top = x[:, 1].max() + 0.5 * d
    bulk = (x[:, 0] > 2 * d) & (x[:, 0] < x[:, 0].max() - 2 * d) & (x[:, 1] > 2 * d) & (x[:, 1] < top - 3 * d)
    coefficient = 0.1 * 0.5 * sim.model.support * sim.pressure.sound_speed
    zero = np.zeros((n, 3))
    corrected = np.abs(_rate(sim, zero, coefficient)[bulk]).mean()
    molteni = np.abs(_rate(sim, zero, coefficient, stiffness=1e30)[bulk]).mean()
    # Molteni's rate: the Laplacian of rho's linear profile is 0, but its SPH estimate on 2 neighbour shells is not
    assert molteni > 1e-3
    assert corrected < 0.1 * molteni  # measured 0.05: the correction is Tait's linearisation about rho0


def test_still_tank_stays_still_and_hydrostatic():
    """0.3 s of the tank at d = 4 cm with water's viscosity: mean speed < 5 mm/s, bulk pressure within 0.5 % of rho0 g (H - y)."""
    sim = tank(["output.frames=3", "output.frame_rate=10"])
    for _ in range(3):
        sim.advance_frame()
    f = sim.frame()
    speed = float(f.point_data["speed"].mean())
    error = bulk_pressure_error(f.positions, f.point_data["pressure"], sim.model.spacing, sim.model.rest_density)
    assert 0.0 <= speed < 5e-3, speed
    assert 0.0 <= error < 0.005, error


def test_density_floor_where_pressure_is_clamped():
    """With clamped pressure the carried density never falls below rho0 (a splash particle carries no deficit into an
    impact); without clamping (periodic flows) it may. Without the floor a WCSPH dam break at d = 4 cm lost a particle
    through a wall at t = 0.68 s with densities down to 349 kg/m^3; with it, it ran its 3 s (``turbsph run
    sample_scenes/dam_break.toml --conventional --set solver.method=wcsph --set particles.spacing=0.04``).
    Broken on purpose: the floor dropped from ``integrate_density`` (this test failed)."""
    from turbsph.solver.density import integrate_density

    rate = wp.array(np.array([-1.0e5, 1.0e5], dtype=np.float32), dtype=float, device=DEVICE)
    dt = wp.array(np.array([1.0e-3], dtype=np.float32), dtype=float, device=DEVICE)
    for floor, expected in ((1000.0, [1000.0, 1100.0]), (0.0, [900.0, 1100.0])):
        rho = wp.array(np.array([1000.0, 1000.0], dtype=np.float32), dtype=float, device=DEVICE)
        wp.launch(integrate_density, dim=2, inputs=[rate, dt, floor, rho], device=DEVICE)
        np.testing.assert_allclose(rho.numpy(), expected, rtol=1e-6)
