"""DFSPH's still tank frame by frame: mean speed, bulk pressure error, pressure slope and mean density (CPU).

    python lab/dfsph_still_tank.py docs/benchmarks/cpu/dfsph_still_tank.json

sample_scenes/hydrostatic.toml (water's viscosity, d = 2 cm) under DFSPH for 2 s, frames every 0.1 s, at the default
tolerances and at a 10x tighter density tolerance (with and without the divergence tolerance tightened too). Per frame:
the mean speed; the mean |p - rho0 g (H - y)| over the bulk (2d above the floor to 2d below the surface) as a fraction
of rho0 g H; the slope of a line fit of p(y) against -rho0 g; the mean summed density over rho0; iterations per step.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from still_tank import hydrostatic_bulk  # lab/ is on the path of a script run from it
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
CASES = {
    "default": [],
    "density tolerance 1e-4": ["solver.dfsph.max_density_error=0.0001"],
    "both tolerances 1e-4": ["solver.dfsph.max_density_error=0.0001", "solver.dfsph.max_divergence_error=0.0001"],
}


def run(name: str) -> dict:
    scene = load_scene(REPO / "sample_scenes" / "hydrostatic.toml", ["solver.method=dfsph", "output.frame_rate=10", *CASES[name]])
    sim = Simulation(scene, device="cpu")
    d, rho0, g = scene.particles.spacing, sim.model.rest_density, 9.81
    frames, t0 = [], time.perf_counter()
    for _ in range(20):
        sim.advance_frame()
        f = sim.frame()
        y, p = f.positions[:, 1], f.point_data["pressure"]
        bulk, _, error = hydrostatic_bulk(f, d, rho0, g)
        frames.append({
            "t": sim.time, "mean_speed_mm_s": 1e3 * float(f.point_data["speed"].mean()),
            "bulk_pressure_error": error,
            "slope_error": float(np.polyfit(y[bulk], p[bulk], 1)[0] / (-rho0 * g) - 1.0),
            "mean_density_excess": float(f.point_data["density"].mean() / rho0 - 1.0),
            "iterations_per_step": sim.stats.pressure_iterations / max(sim.stats.steps, 1),
        })
    return {"case": name, "overrides": CASES[name], "particles": sim.particle_count, "wall_s": time.perf_counter() - t0, "frames": frames}


def main(out: str) -> None:
    rows = []
    for name in CASES:
        r = run(name)
        rows.append(r)
        print(name)
        for f in r["frames"][1::2]:
            print(f"  t={f['t']:.1f} mean {f['mean_speed_mm_s']:.1f} mm/s  bulk {100 * f['bulk_pressure_error']:.2f} %  slope "
                  f"{100 * f['slope_error']:+.2f} %  density {100 * f['mean_density_excess']:+.3f} %  it/step {f['iterations_per_step']:.1f}", flush=True)
    Path(out).write_text(json.dumps({"command": "python lab/dfsph_still_tank.py " + out, "date": time.strftime("%Y-%m-%d %H:%M"),
                                     "machine": "this project's 2-vCPU VM (CPU)", "rows": rows}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1])
