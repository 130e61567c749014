"""Why the still tank moves: three probes of the hydrostatic tank with water's viscosity (CPU).

    python lab/still_tank_probe.py balance [KEY=VALUE ...]   net vertical acceleration per layer of the rest lattice
                                                            under the exact hydrostatic pressure (what the walls miss)
    python lab/still_tank_probe.py zero [KEY=VALUE ...]      run 1.6 s, zero every velocity at 0.3, 0.6, 0.9, 1.2 s:
                                                            does the motion come back (the state is not an equilibrium)?
    python lab/still_tank_probe.py density [KEY=VALUE ...]   per frame: mean speed, interior density range, PCISPH
                                                            iterations and particles per 2 cm layer (rearrangement)

KEY=VALUE are scene overrides on sample_scenes/hydrostatic.toml (default solver.method=pcisph, nu = 1e-6).
Prints a table; the findings are in docs/lab/log.md ("Still tank: where the motion comes from").
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import warp as wp

from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
WATER = ["solver.method=pcisph", "fluid.viscosity=1e-6", "boundary.viscosity=1e-6", "output.frames=40", "output.frame_rate=10"]


def simulation(overrides: list[str]) -> Simulation:
    return Simulation(load_scene(REPO / "sample_scenes" / "hydrostatic.toml", [*WATER, *overrides]), device="cpu")


def balance(overrides: list[str]) -> None:
    """a_y + g per layer with p = rho0 g (H - y) on the rest lattice (interior columns, and the wall-adjacent column's a_x)."""
    from turbsph.solver.forces import pressure_accelerations_kernel

    sim = simulation(overrides)
    s, b, n, d = sim.state, sim.boundary, sim.particle_count, sim.model.spacing
    x = s.x.numpy()[:n]
    top = x[:, 1].max() + 0.5 * d
    s.pressure.assign(np.concatenate([sim.model.rest_density * 9.81 * (top - x[:, 1]), np.zeros(s.capacity - n)]).astype(np.float32))
    b.update_pressure(sim.launch, s.x, s.rho, s.pressure, sim.params, True)
    accel = wp.zeros_like(s.accel)
    sim.launch(pressure_accelerations_kernel(b.extrapolates_pressure), n, [s.x, s.rho, s.pressure, sim.fluid_nb.lists, b.x, b.psi, b.pressure, b.lists, sim.params, accel])
    a = accel.numpy()[:n]
    print(f"{'layer y [m]':>11} {'a_y - g, interior [m/s^2]':>26} {'a_x next to the left wall':>26}")
    for y in np.unique(np.round(x[:, 1], 4)):
        layer = np.abs(x[:, 1] - y) < 1e-4
        inner = layer & (x[:, 0] > 3 * d) & (x[:, 0] < x[:, 0].max() - 2 * d)
        print(f"{y:11.3f} {a[inner, 1].mean() - 9.81:26.3f} {a[layer & (x[:, 0] < d), 0].mean():26.3f}")


def zero(overrides: list[str]) -> None:
    sim = simulation(overrides)
    print(f"{'t [s]':>6} {'mean |u| [mm/s]':>16} {'max |u| [mm/s]':>15}")
    for frame in range(16):
        sim.advance_frame()
        zeroed = frame in (2, 5, 8, 11)
        if zeroed:
            sim.state.u.zero_()
            sim.state.v_half.zero_()
        speed = np.linalg.norm(sim.frame().point_data["velocity"], axis=1)
        print(f"{sim.time:6.2f} {1e3 * speed.mean():16.1f} {1e3 * speed.max():15.0f}{'  (velocities zeroed)' if zeroed else ''}")


def density(overrides: list[str]) -> None:
    sim = simulation(overrides)
    d = sim.model.spacing
    print(f"{'t [s]':>6} {'mean |u|':>9} {'interior rho [min, mean, max]':>30} {'iter/step':>9} {'top y':>7}  particles per 2 cm layer (bottom 3 .. top 3)")
    for _ in range(10):
        sim.advance_frame()
        f = sim.frame()
        x, rho, speed = f.positions, f.point_data["density"], np.linalg.norm(f.point_data["velocity"], axis=1)
        inner = (x[:, 1] > 3 * d) & (x[:, 1] < 0.3) & (x[:, 0] > 3 * d) & (x[:, 0] < 0.4 - 3 * d)
        layers = np.histogram(x[:, 1], bins=np.arange(0.0, 0.44, 0.02))[0]
        st = sim.reset_stats()
        print(f"{f.time:6.2f} {1e3 * speed.mean():9.1f} {rho[inner].min():9.1f} {rho[inner].mean():9.1f} {rho[inner].max():9.1f} "
              f"{st.pressure_iterations / max(st.steps, 1):9.1f} {x[:, 1].max():7.4f}  {layers[:3]} .. {layers[-4:-1]}")


if __name__ == "__main__":
    probes = {"balance": balance, "zero": zero, "density": density}
    if len(sys.argv) < 2 or sys.argv[1] not in probes:
        sys.exit(f"usage: python lab/still_tank_probe.py {{{','.join(probes)}}} [KEY=VALUE ...]")
    probes[sys.argv[1]](sys.argv[2:])
