"""PCISPH's mean-density tolerance against its cost and the hydrostatic pressure (CPU).

    python lab/pcisph_tolerance.py docs/benchmarks/cpu/pcisph_tolerance.json

For solver.pcisph.max_density_error in (0.01, 0.001): the dam break of sample_scenes/dam_break.toml, conventional, at
d = 4 cm for 0.4 s (iterations per step, steps, CPU seconds) and the hydrostatic tank with water's viscosity at
d = 13.3 mm for 1 s (the bulk pressure error of lab/still_tank.py).
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
CONVENTIONAL = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0"]


def dam_break(tol: float) -> dict:
    scene = load_scene(REPO / "sample_scenes" / "dam_break.toml", ["particles.spacing=0.04", "output.frames=10", *CONVENTIONAL,
                                                                   f"solver.pcisph.max_density_error={tol!r}"])
    sim = Simulation(scene, device="cpu")
    t0 = time.process_time()
    for _ in range(scene.output.frames):
        sim.advance_frame()
    return {"case": "dam_break d=4cm 0.4 s", "max_density_error": tol, "particles": sim.particle_count, "steps": sim.step_count,
            "iterations_per_step": sim.stats.pressure_iterations / max(sim.stats.steps, 1), "cpu_seconds": time.process_time() - t0}


def tank(tol: float) -> dict:
    scene = load_scene(REPO / "sample_scenes" / "hydrostatic.toml", ["solver.method=pcisph", "fluid.viscosity=1e-6", "boundary.viscosity=1e-6",
                                                                     "particles.spacing=0.013333333333333334", "output.frames=10",
                                                                     f"solver.pcisph.max_density_error={tol!r}"])
    sim = Simulation(scene, device="cpu")
    t0 = time.process_time()
    for _ in range(scene.output.frames):
        sim.advance_frame()
    f = sim.frame()
    d, rho0, g = sim.model.spacing, sim.model.rest_density, 9.81
    y, p = f.positions[:, 1], f.point_data["pressure"]
    top = np.sort(y)[-max(1, len(y) // 20):].mean() + 0.5 * d
    bulk = (y > 2 * d) & (y < top - 2 * d)
    error = float(np.abs(p[bulk] - rho0 * g * (top - y[bulk])).mean() / (rho0 * g * top))
    return {"case": "hydrostatic d=13.3mm 1 s", "max_density_error": tol, "particles": sim.particle_count, "steps": sim.step_count,
            "iterations_per_step": sim.stats.pressure_iterations / max(sim.stats.steps, 1), "pressure_error": error,
            "mean_speed": float(f.point_data["speed"].mean()), "cpu_seconds": time.process_time() - t0}


def main(out: str) -> None:
    rows = []
    for tol in (0.01, 0.001):
        for fn in (dam_break, tank):
            rows.append(fn(tol))
            print(rows[-1], flush=True)
    record = {"machine": {"platform": platform.platform(), "processor": platform.processor(), "date": time.strftime("%Y-%m-%d")}, "rows": rows}
    Path(out).write_text(json.dumps(record, indent=1) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "pcisph_tolerance.json")
