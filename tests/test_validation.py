"""Accuracy against analytic solutions and experiments (CPU, small resolutions; tolerances stated).

Measured on this project's CPU runs (2026-12-12), for orientation:
hydrostatic bulk pressure max bin error 5.2 % (WCSPH) / 6.0 % (PCISPH) of rho0 g H, slope error 5.3 % / 6.8 %;
Taylor-Green (d = 0.025, t = 0.5) kinetic energy 12 % below analytic, decay-rate error 12 %, L1 velocity error 19 %;
Koshizuka-Oka surge front mean relative error 11.9 % (KO 1996), 14.5 % / 15.1 % (Martin & Moyce), SPH leading.
"""

import pytest

import validation_cases as vc


@pytest.mark.parametrize("method", ["wcsph", "pcisph"])
def test_hydrostatic_pressure(method):
    r = vc.run_hydrostatic(method, ["output.frames=15"])
    print(method, r)
    assert r["inside"], "a particle left the tank"
    assert r["ids_kept"] and r["particles"] == 2400
    assert r["bin_error_max"] < 0.10  # bulk layer-mean pressure within 10 % of rho0 g H
    assert r["slope_error"] < 0.10  # dp/dy within 10 % of -rho0 g
    assert r["max_speed"] < 0.1  # settled


def test_taylor_green_decay():
    r = vc.run_taylor_green(["particles.spacing=0.025", "domain.hi=[1.0,1.0,0.125]", "fluid_blocks.0.hi=[1.0,1.0,0.125]", "output.frame_rate=10"])
    print(r)
    assert r["decay_rate_error"] < 0.20
    assert r["ke_error_end"] < 0.20
    assert r["l1_end"] < 0.30


def test_dam_break_surge_front():
    r = vc.run_surge_front()
    print({k: v for k, v in r.items() if k not in ("T", "Z")})
    assert r["T"][-1] >= 2.7
    assert r["ko1996"] < 0.20
    assert r["mm_a1.125in"] < 0.25 and r["mm_a2.25in"] < 0.25
    # the front moves monotonically forward until it reaches the far wall
    z = r["Z"]
    assert all(b >= a - 1e-3 for a, b in zip(z, z[1:]))
