"""Where f_ext enters the step (``turbulence.external_force``).

``after_solve`` (default): the method's f_ext (confinement of every scale, and with Hermite on the viscosity on u_t) is
added to u_{t+1/2} and a_t after the pressure solve. ``before_solve``: it is held and added to the next step's
non-pressure forces, so the pressure solve and the Hermite tangents see it.

Broken on purpose: the held f_ext not cleared after it is added (``add_external_force``): the second call below then
stayed held and the "cleared" check failed; the wiring left out of PCISPH's non-pressure forces: the first test failed.
"""

from __future__ import annotations

import numpy as np

from devices import DEVICE
from paths import SCENES
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

METHOD = ["turbulence.hermite=true", "turbulence.large.k=0.5", "turbulence.normal.k=1", "turbulence.small.k=0.05"]


def test_before_solve_adds_the_held_force_to_the_non_pressure_forces_once():
    sim = Simulation(load_scene(SCENES / "quick.toml", [*METHOD, "turbulence.external_force=before_solve"]), device=DEVICE)
    sim.advance_frame()
    n = sim.particle_count
    held = sim.turbulence.pending_external_force.numpy()[:n].copy()
    assert np.abs(held).max() > 1e-3  # the method's forces of the last step are waiting
    sim.pressure.forces_nonpressure()
    with_force = sim.pressure.accel_np.numpy()[:n].copy()
    assert np.abs(sim.turbulence.pending_external_force.numpy()[:n]).max() == 0.0  # used once, then cleared
    sim.pressure.forces_nonpressure()
    without = sim.pressure.accel_np.numpy()[:n]
    np.testing.assert_allclose(with_force - without, held, atol=1e-5 * max(1.0, float(np.abs(held).max())))
    assert "external force" not in [name for name, _ in sim.passes]


def test_after_solve_keeps_the_external_force_pass_and_no_held_force():
    sim = Simulation(load_scene(SCENES / "quick.toml", METHOD), device=DEVICE)
    assert sim.turbulence.pending_external_force is None and sim.pressure.external is None
    assert "external force" in [name for name, _ in sim.passes]


def test_before_solve_checkpoint_carries_the_held_force(tmp_path):
    from turbsph.solver.checkpoint import load_simulation_state, simulation_state_dict

    overrides = [*METHOD, "turbulence.external_force=before_solve"]
    a = Simulation(load_scene(SCENES / "quick.toml", overrides), device=DEVICE)
    a.advance_frame()
    state = simulation_state_dict(a)
    assert "turbulence.carried.external_force" in state
    b = Simulation(load_scene(SCENES / "quick.toml", overrides), device=DEVICE)
    load_simulation_state(b, state)
    a.advance_frame()
    b.advance_frame()
    np.testing.assert_array_equal(a.frame().positions, b.frame().positions)
