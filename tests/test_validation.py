"""Accuracy against analytic solutions and experiments (CPU, small resolutions; tolerances stated).

Measured on this project's CPU runs (2026-12-17), for orientation: each test's docstring; the Koshizuka-Oka surge
front mean relative error 12.1 % (KO 1996), 15.3 % / 15.3 % (Martin & Moyce), SPH leading.
"""

import pytest

import validation_cases as vc


@pytest.mark.parametrize("method, density, frames, average, bin_bound, slope_bound, speed_bound",
                         [("wcsph", "", 10, 5, 0.005, 0.005, 0.01), ("pcisph", "summation", 15, 5, 0.01, 0.01, 0.15),
                          ("dfsph", "summation", 15, 10, 0.02, 0.02, 0.15), ("pcisph", "surface_carried", 15, 5, 0.01, 0.01, 0.05),
                          ("dfsph", "surface_carried", 15, 10, 0.01, 0.01, 0.02)])
def test_hydrostatic_pressure(method, density, frames, average, bin_bound, slope_bound, speed_bound):
    """The sample tank (water's viscosity), 1.0 s under WCSPH (its 3,510 steps are most of this test's time), 1.5 s under
    PCISPH and DFSPH; layer means over the last 0.5 s (DFSPH: 1.0 s, the period of its pressure's swing). The frames
    carry the pressure of the solve at their positions (the step from the frame time). Measured 2026-12-18: largest
    layer error 0.018 % WCSPH (continuity density) / 0.23 % PCISPH / 0.91 % DFSPH (summed density) of rho0 g H, slope
    error 0.027 % / 0.11 % / 0.52 %, largest speed 4.9 / 95 / 78 mm/s (the summed density's free surface is unstable,
    docs/method.md); on the surface-carried density PCISPH 0.29 % layer, 0.35 % slope, 20 mm/s, DFSPH 0.13 %, 0.27 %,
    5.9 mm/s (its defaults: the Chebyshev semi-iteration at 0.9 and a 0.05 % tolerance; plain Jacobi at 0.1 %, the
    defaults before, 0.42 %, 0.56 %, 5.0 mm/s; the semi-iteration at 0.1 % 1.65 %: it failed the bound) (the tighter bounds of those rows; the summation's speeds fail them). DFSPH's pressure swings from step to
    step (bulk error 0.2 % to 5.8 % of rho0 g H over 12 consecutive steps at 1.4 s, surface-carried): taken from the
    step that ends at each frame instead, the same runs gave 0.69 % / 1.55 % and 0.093 % / 0.083 %. DFSPH with ``solver.dfsph.warm_start = 0.5`` on the summation: 1.49 % layer, 0.79 % slope (its bulk pressure
    swings between 0.5 % and 4.7 % of rho0 g H with a period near 1 s). Seen failing on purpose: the pressure force's 1/M left out under
    PCISPH (largest layer error 5.0 %, slope 5.4 %: the lattice's gradient moment M = 0.950); ``particles.kernel=cubic_spline``
    (WCSPH at 1.0 s: the lattice rearranges: 4.3 % layer, 4.3 % slope, 150 mm/s); ``boundary.pressure=akinci`` under DFSPH
    (3.9 % layer, 3.5 % slope, 256 mm/s, a particle out of the tank; 6.0 % with the warm start at 0.5); ``solver.wcsph.density=summation`` (WCSPH at 1.0 s: 5.1 % layer, 2.1 % slope,
    377 mm/s, a particle out of the tank)."""
    r = vc.run_hydrostatic(method, [f"output.frames={frames}", *([f"solver.{method}.density={density}"] if density else [])],
                           average_frames=average)
    print(method, density, r)
    assert r["inside"], "a particle left the tank"
    assert r["ids_kept"] and r["particles"] == 2400
    assert r["layers"] >= 5
    assert r["bin_error_max"] < bin_bound  # bulk layer-mean pressure, a fraction of rho0 g H
    assert r["slope_error"] < slope_bound  # dp/dy against -rho0 g
    assert r["max_speed"] < speed_bound


def test_taylor_green_decay():
    """2D vortex, Re 100, d = L/40, WCSPH (continuity density, delta-SPH) with shifting, t = 0.5 against the analytic decay.

    Measured 2026-12-17 (CPU, Wendland C2, docs/benchmarks/cpu/kernel_viscosity_normalised.json): energy error at t = 0.5
    6.6 %, fitted decay-rate error 3.2 %, L1 velocity error 4.0 % (at L/50, the accurate core's resolution: 2.2 %,
    docs/benchmarks/cpu/viscosity_check_wendland.json). Seen failing on purpose: ``solver.wcsph.density=summation`` (no
    density diffusion: decay-rate error 22.6 %, L1 37 %, the compressive noise left undamped); Monaghan's 2(d+2)
    nu (u_ij . x_ij) viscosity (energy error 12.1 %, on the summation); particle shifting off (energy error 99 %).
    """
    r = vc.run_taylor_green(["particles.spacing=0.025", "domain.hi=[1.0,1.0,0.125]", "fluid_blocks.0.hi=[1.0,1.0,0.125]", "output.frame_rate=10"])
    print(r)
    assert 0.0005 < r["decay_rate_error"] < 0.04
    assert 0.002 < r["ke_error_end"] < 0.08
    assert 0.005 < r["l1_end"] < 0.08


def test_dam_break_surge_front():
    r = vc.run_surge_front()
    print({k: v for k, v in r.items() if k not in ("T", "Z")})
    assert r["T"][-1] >= 2.7
    assert r["ko1996"] < 0.20
    assert r["mm_a1.125in"] < 0.25 and r["mm_a2.25in"] < 0.25
    # the front moves monotonically forward until it reaches the far wall
    z = r["Z"]
    assert all(b >= a - 1e-3 for a, b in zip(z, z[1:]))


def test_reference_data_travel_with_the_package():
    """The reference files are read from pipelines/data/validation/ (installed with the package), not from outside the clone.
    Broken on purpose: the old default, REPO.parent / "shared" / "validation", made this fail."""
    import os
    from pathlib import Path

    import turbsph.pipelines as pipelines

    package_data = Path(pipelines.__file__).resolve().parent / "data" / "validation"
    if not os.environ.get("TURBSPH_VALIDATION_DIR"):
        assert vc.VALIDATION == package_data
    for name in ("README.md", "dam_break_surge_front.csv", "tgv3d_re1600_spectral_512.gdiag"):
        assert (package_data / name).is_file(), name
    assert set(vc.load_surge_front()) == {"ko1996", "mm_a1.125in", "mm_a2.25in"}
    ref = vc.load_tgv3d_reference()
    assert ref.shape[1] == 4 and ref[0, 1] == pytest.approx(0.125, abs=1e-4)  # E(0) = U0^2 / 8


def test_taylor_green_3d_scene_sets_the_reference_field():
    """sample_scenes/taylor_green_3d.toml's initial_flow gives validation.taylor_green_3d_velocity at every particle, to one
    float32 rounding (the scene evaluates it at the float64 lattice, the frame stores float32 positions).
    Broken on purpose: the scene's amplitude set to 1.01 (--set initial_flow.amplitude=1.01) made this fail."""
    import numpy as np

    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation
    from turbsph.pipelines.bench.common import sample_scene

    sim = Simulation(load_scene(sample_scene("taylor_green_3d.toml"), vc.taylor_green_3d_overrides(12)), device="cpu")
    frame = sim.frame()
    expected = vc.taylor_green_3d_velocity(frame.positions.astype(np.float64))
    assert len(expected) == 12**3
    assert np.abs(frame.point_data["velocity"] - expected).max() < 2.5e-7
    assert np.abs(expected).max() > 0.5  # a real field, not zeros on both sides
