"""DFSPH (Bender & Koschier 2015, 2017): its solves hold their tolerances, its graph path computes what its
host loop computes, and it runs the paper's method on top as the other solvers do.

Broken on purpose: the Jacobi update's kappa step without the factor alpha (the three tolerance tests
failed). Not caught here: the divergence residual's units (the dam break's start-of-step divergence is
almost nil after a converged density solve). DFSPH's wall pressure in the density solve is guarded by the sample-tank
test (tests/test_validation.py: with ``boundary.pressure = "akinci"`` its layer error is 3.9 %, bounded at 1 %).
"""

from __future__ import annotations

import numpy as np
import pytest

from devices import DEVICE
from paths import SCENES
from turbsph.solver.scene import CONVENTIONAL_OVERRIDES, load_scene
from turbsph.solver.simulation import Simulation

DFSPH = ["solver.method=dfsph"]
METHOD = ["turbulence.hermite=true", "turbulence.large.k=0.5", "turbulence.normal.k=1", "turbulence.small.k=0.05"]


@pytest.mark.parametrize("target", [1e-3, 3e-4])
def test_constant_density_solve_holds_its_tolerance(target):
    sim = Simulation(load_scene(SCENES / "quick.toml", [*DFSPH, f"solver.dfsph.max_density_error={target}"]), device=DEVICE)
    worst, iterations, steps = 0.0, 0, 0
    for _ in range(6):
        sim.advance_frame()
        st = sim.reset_stats()
        worst = max(worst, st.max_density_error)
        iterations += st.pressure_iterations
        steps += st.steps
    print(target, worst, iterations / steps)
    assert 0.0 < worst <= target  # the mean compression after every solve (the dam break does compress)
    assert sim.scene.solver.dfsph.min_iterations <= iterations / steps < sim.scene.solver.dfsph.max_iterations


def _first_density_solve(extra):
    """The still tank's first step under DFSPH at a tight tolerance: (density-solve iterations, pressure of that solve)."""
    scene = load_scene(SCENES / "hydrostatic.toml", [*DFSPH, "solver.dfsph.max_density_error=2e-5", "solver.dfsph.max_iterations=400",
                                                     "solver.dfsph.divergence_solve=false", *extra])
    sim = Simulation(scene, device=DEVICE)
    sim.begin_free_run()
    sim.run_steps(1)
    return sim.pressure.last[0], sim.state.pressure.numpy()[: sim.particle_count].astype(np.float64)


def test_the_chebyshev_semi_iteration_reaches_the_jacobi_solution_in_fewer_iterations():
    """solver.dfsph.chebyshev = 0.9 (Wang 2015) against plain Jacobi on the same solve (the still tank's first step,
    tolerance 2e-5): the same pressure within 0.5 % of rho0 g H everywhere, in at most 60 % of the iterations (measured
    2026-12-18: 0.12 %, 122 against 281 iterations). Broken on purpose: the iterate before never stored (kappa^{k-1}
    stale: the solve diverged, pressure 1e8 rho0 g H off). It guards the fixed point and the gain, not the schedule:
    the weight 4 / (4 - rho omega) for 4 / (4 - rho^2 omega) still converged (89 iterations, 0.35 %) and passed."""
    plain_iterations, plain = _first_density_solve(["solver.dfsph.chebyshev=0"])
    fast_iterations, fast = _first_density_solve(["solver.dfsph.chebyshev=0.9"])
    rho_g_h = 1000.0 * 9.81 * 0.4
    print(plain_iterations, fast_iterations, np.abs(fast - plain).max() / rho_g_h)
    assert 20 < plain_iterations < 400 and fast_iterations <= 0.6 * plain_iterations
    assert np.abs(fast - plain).max() < 0.005 * rho_g_h
    assert plain.max() > 0.5 * rho_g_h  # the solve did build the column's pressure


def test_divergence_solve_converges_within_its_tolerance():
    sim = Simulation(load_scene(SCENES / "quick.toml", DFSPH), device=DEVICE)
    tol = sim.scene.solver.dfsph.max_divergence_error
    sim.advance_frame()
    sim.begin_free_run()
    work = 0.0
    for _ in range(20):
        sim.run_steps(1)
        iterations, mean = sim.pressure.last_divergence
        assert 1 <= iterations < sim.scene.solver.dfsph.max_iterations
        assert mean <= tol
        n = sim.particle_count
        work = max(work, float(sim.pressure.source.numpy()[:n].max()))  # after the step: the density solve's rho_adv
    assert 1.0 < work < 1.2  # the flow compresses somewhere, by a little


def test_the_step_has_the_dfsph_passes_in_place():
    sim = Simulation(load_scene(SCENES / "quick.toml", [*DFSPH, "turbulence.hermite=false"]), device=DEVICE)
    names = [n for n, _ in sim.passes]
    assert names[:6] == ["time step", "neighbors", "density", "DFSPH factor", "divergence solve (DFSPH)", "velocity at t"]
    assert names[6:9] == ["non-pressure forces", "pressure (DFSPH)", "kick"]
    off = Simulation(load_scene(SCENES / "quick.toml", [*DFSPH, "solver.dfsph.divergence_solve=false"]), device=DEVICE)
    assert "divergence solve (DFSPH)" not in [n for n, _ in off.passes]


@pytest.mark.parametrize("overrides", [[], METHOD], ids=["dfsph", "dfsph+method"])
def test_graph_frames_equal_host_loop_frames(overrides):
    frames = []
    for graph in (False, True):
        sim = Simulation(load_scene(SCENES / "quick.toml", [*DFSPH, *overrides]), device=DEVICE, graph=graph)
        for _ in range(3):
            sim.advance_frame()
        stats = sim.reset_stats()
        frames.append((sim.use_graph, stats, sim.frame()))
    (g0, s0, host), (g1, s1, graph) = frames
    assert not g0 and g1
    assert s0.steps == s1.steps
    if DEVICE != "cpu" and overrides:
        # CUDA: the method's float atomics (instant-kernel sums) make every run differ in rounding; the H200 gave 131
        # against 134 iterations over 60 steps, so the two paths agree to rounding, not bit for bit
        assert abs(s0.pressure_iterations - s1.pressure_iterations) <= 0.05 * s0.pressure_iterations
        assert np.abs(host.positions - graph.positions).max() < 0.01 * sim.model.spacing
        return
    assert s0.pressure_iterations == s1.pressure_iterations
    assert np.array_equal(host.positions, graph.positions)
    for key in host.point_data:
        assert np.array_equal(host.point_data[key], graph.point_data[key]), key


def test_the_cached_pair_gradients_and_alpha_are_their_definitions():
    """The step's cached grad W_ij (0 in the self slot), grad W_ib and the walls' sum of V_b grad W_ib, and alpha_i =
    M / (sum_j |V_j grad W_ij|^2 + |sum_j V_j grad W_ij + sum_b V_b grad W_ib|^2), against numpy from the positions and
    the lists, at every particle of a dam break under way (walls, a free surface, a disordered arrangement). Broken on
    purpose: the walls' sum left out of alpha (failed: alpha 0.35x its definition at the first particle, on the floor,
    where the lattice walls' sum cancels the fluid's), and the wall loop stopping one slot early (failed: the last
    cached wall slot stale, 2.42 against 0.166). Not caught: V_b = V instead of psi_b / rho0, the same here (the domain
    walls' psi_b is m)."""
    from turbsph.solver.kernels import sph_grad_w_np

    sim = Simulation(load_scene(SCENES / "quick.toml", [*DFSPH, "turbulence.hermite=false"]), device=DEVICE)
    sim.advance_frame()
    sim._neighbors()
    sim._density()
    sim.pressure.compute_factor()
    n, m, b = sim.particle_count, sim.model, sim.boundary
    x, bx, psi = sim.state.x.numpy()[:n], b.x.numpy(), b.psi.numpy()
    fc, fi = sim.fluid_nb.lists.count.numpy()[:n], sim.fluid_nb.lists.index.numpy()
    bc, bi = b.lists.count.numpy()[:n], b.lists.index.numpy()
    gf, gb, gs = (a.numpy() for a in sim.pressure.gradient_cache)
    alpha = sim.pressure.factor.numpy()[:n]
    vol = m.mass / m.rest_density
    near_wall = 0
    for i in range(n):
        js, bs = fi[i, : fc[i]], bi[i, : bc[i]]
        want_f = vol * sph_grad_w_np(x[i] - x[js], m.support, m.kernel)
        want_f[js == i] = 0.0
        want_b = (psi[bs] / m.rest_density)[:, None] * sph_grad_w_np(x[i] - bx[bs], m.support, m.kernel)
        scale = np.abs(want_f).max()
        np.testing.assert_allclose(vol * gf[i, : fc[i]], want_f, rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose((psi[bs] / m.rest_density)[:, None] * gb[i, : bc[i]], want_b, rtol=0, atol=1e-5 * scale)
        np.testing.assert_allclose(gs[i], want_b.sum(axis=0), rtol=0, atol=1e-5 * scale)
        total = want_f.sum(axis=0) + want_b.sum(axis=0)
        want_alpha = 1.0 / (((want_f**2).sum() + total @ total) * m.gradient_scale)
        assert abs(alpha[i] - want_alpha) <= 1e-4 * want_alpha, (i, alpha[i], want_alpha)
        near_wall += bc[i] > 0
    assert near_wall > 0.2 * n  # the walls' terms are exercised


def test_a_narrow_still_tank_stays_still():
    """Water 0.4 m deep between walls 0.24 m apart (x periodic, 2,400 particles, water's viscosity), 0.3 s from rest:
    the mean speed stays below 10 mm/s in every frame (measured 3.4, 2.9, 4.5 mm/s).

    Broken on purpose: ``solver.dfsph.warm_start = 0.5`` (SPlisHSPlasH's; the default before): the column breathes with a
    growing amplitude, 70, 132, 145 mm/s (the same tank with walls 0.4 m apart stays at 8 mm/s either way)."""
    sets = [*DFSPH, 'domain.periodic=["x"]', "domain.hi=[0.2,0.6,0.24]", "fluid_blocks.0.hi=[0.2,0.4,0.24]", "fluid.viscosity=1e-6",
            "boundary.viscosity=1e-6", "output.frame_rate=10"]
    sim = Simulation(load_scene(SCENES / "hydrostatic.toml", sets), device=DEVICE)
    speeds = []
    for _ in range(3):
        sim.advance_frame()
        speeds.append(float(sim.frame().point_data["speed"].mean()))
    assert 0.0 < max(speeds) < 0.010, speeds


@pytest.mark.skipif(DEVICE != "cpu", reason="fitted lists are the CPU host loop's")
def test_fitted_lists_and_their_growth_leave_the_frames_bitwise_unchanged(monkeypatch):
    """The CPU host loop sizes its neighbour lists (and DFSPH's per-slot gradient caches) to their contents and grows
    them on demand (solver/neighbors.py ``NeighborSearch.fit``). Here every list is cut to 8 slots before the run, so the
    first query of the run grows all of them: the frames equal those of lists kept at full size, bitwise, and the caches
    follow the lists' size.

    Broken on purpose: the fluid search's resize hooks not called (the caches kept 96 slots: failed on their width); the
    growth's repeated query dropped (the first step walked truncated lists: the run went non-finite, failed)."""
    from turbsph.solver.simulation import Simulation as Sim

    overrides = [*DFSPH, "particles.spacing=0.04"]
    fitted = Simulation(load_scene(SCENES / "dam_break.toml", overrides), device=DEVICE)
    searches = [fitted.fluid_nb, fitted.boundary.search, fitted.boundary.wall_search]
    assert all(s.fitting for s in searches) and fitted.fluid_nb.lists.max_count < fitted.fluid_nb.max_neighbors
    for s in searches:
        s._resize(8)
    monkeypatch.setattr(Sim, "_fit_neighbor_lists", lambda self: None)
    full = Simulation(load_scene(SCENES / "dam_break.toml", overrides), device=DEVICE)
    assert full.fluid_nb.lists.max_count == full.fluid_nb.max_neighbors and not full.fluid_nb.fitting
    for _ in range(2):
        fitted.advance_frame()
        full.advance_frame()
        a, b = fitted.frame(), full.frame()
        np.testing.assert_array_equal(a.positions, b.positions)
        for name in ("pressure", "density", "velocity"):
            np.testing.assert_array_equal(a.point_data[name], b.point_data[name])
    assert all(8 < s.lists.max_count < s.max_neighbors for s in searches)
    assert fitted.pressure.gradient_cache[0].shape[1] == fitted.fluid_nb.lists.max_count
    assert fitted.pressure.gradient_cache[1].shape[1] == fitted.boundary.search.lists.max_count


@pytest.mark.skipif(DEVICE != "cpu", reason="fitted lists are the CPU host loop's")
def test_a_fitted_list_past_its_ceiling_still_stops_the_run():
    """Each list has its own overflow flag, so the growth of one (which clears its flag) cannot clear another's: here the
    fluid -> boundary lists' ceiling is cut to 4 while the wall -> fluid lists (queried after them) and the fluid lists
    grow from 8; the run stops with the clumping message on the fluid -> boundary lists' overflow.

    Broken on purpose: the wall lists given the fluid -> boundary lists' flag (as before this test; failed on the
    flags' identity), and that sharing with the growth's guard against an earlier raised flag removed (the wall lists'
    growth cleared the flag: the run went on, failed)."""
    from turbsph.solver.health import SimulationError

    sim = Simulation(load_scene(SCENES / "dam_break.toml", [*DFSPH, "particles.spacing=0.04"]), device=DEVICE)
    b = sim.boundary
    flags = [sim.fluid_nb.overflow, *b.overflow_flags]
    assert len(flags) == 3 and len({id(f) for f in flags}) == 3
    b.search.max_neighbors = 4
    b.search._resize(4)
    b.wall_search._resize(8)
    sim.fluid_nb._resize(8)
    with pytest.raises(SimulationError, match="clumped beyond the neighbour-list capacity"):
        sim.advance_frame()
    assert int(b.search.overflow.numpy()[0]) > 4 and int(b.wall_search.overflow.numpy()[0]) == 0
    assert sim.fluid_nb.lists.max_count > 8 and b.wall_search.lists.max_count > 8


@pytest.mark.parametrize("variant", ["method", "conventional"])
def test_the_walks_on_the_cached_gradients_give_the_frames_of_evaluated_ones(variant):
    """DFSPH's force pass and the method's three walks read the per-slot gradients the density pass stored (SlotGradients)
    instead of evaluating them: the frames (positions, velocity, pressure, every vorticity field) are bitwise those of the
    same run with the walks evaluating the gradients.

    Broken on purpose: the walls' slots read from the fluid cache in the force pass (the conventional case failed at
    frame 1; with the method the force pass has gravity alone), and the evolution walk reading slot k + 1 (the method
    case failed at frame 1)."""
    from turbsph.solver.forces import accelerations_kernel

    # the dam break's method (Hermite, three scales, viscosity on u_t in the method's walk), or conventional (viscosity
    # and wall friction in the force pass)
    overrides = [*DFSPH, "particles.spacing=0.04", *(CONVENTIONAL_OVERRIDES if variant == "conventional" else [])]
    cached = Simulation(load_scene(SCENES / "dam_break.toml", overrides), device=DEVICE)
    evaluated = Simulation(load_scene(SCENES / "dam_break.toml", overrides), device=DEVICE)
    assert (cached.turbulence.gradient_source is not None) == (variant == "method")
    if variant == "method":
        evaluated.turbulence.gradient_source = None
        evaluated.turbulence._make_walks(cached=False)
    evaluated.pressure.forces_kernel = accelerations_kernel(evaluated.boundary.extrapolates_pressure, cached=False)
    for _ in range(2):
        cached.advance_frame()
        evaluated.advance_frame()
        a, b = cached.frame(), evaluated.frame()
        np.testing.assert_array_equal(a.positions, b.positions)
        for name in a.point_data:
            np.testing.assert_array_equal(a.point_data[name], b.point_data[name], err_msg=name)
