"""Still water: the hydrostatic tank with water's viscosity, per pressure solver, 2 s simulated (CPU).

    python lab/still_tank.py docs/benchmarks/cpu/still_tank.json [--solvers pcisph,wcsph,dfsph] [--set KEY=VALUE ...]

Per solver and frame: mean and largest particle speed, and the mean |p - rho0 g (H - y)| over the bulk
(from 2d above the floor to 2d below the surface) as a fraction of rho0 g H. Prints a table; writes every
row. The accurate-core issue's targets: mean speed <= 5 mm/s after 2 s, pressure within 1 %.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
WATER = ["fluid.viscosity=1e-6", "boundary.viscosity=1e-6", "output.frames=20", "output.frame_rate=10"]


def hydrostatic_bulk(frame, d: float, rho0: float, g: float) -> tuple:
    """(bulk mask, free-surface height H, mean |p - rho0 g (H - y)| over the bulk / (rho0 g H)) of a tank frame: H is the
    top 5 % of the particles' heights plus d/2; the bulk lies from 2d above the floor to 2d below H."""
    y, p = frame.positions[:, 1], frame.point_data["pressure"]
    top = np.sort(y)[-max(1, len(y) // 20):].mean() + 0.5 * d
    bulk = (y > 2 * d) & (y < top - 2 * d)
    return bulk, top, float(np.abs(p[bulk] - rho0 * g * (top - y[bulk])).mean() / (rho0 * g * top))


def run(method: str, overrides: list[str]) -> dict:
    scene = load_scene(REPO / "sample_scenes" / "hydrostatic.toml", [f"solver.method={method}", *WATER, *overrides])
    sim = Simulation(scene, device="cpu")
    d, rho0, g = sim.model.spacing, sim.model.rest_density, 9.81
    rows, t0 = [], time.perf_counter()
    for _ in range(scene.output.frames):
        steps0, iters0 = sim.step_count, sim.stats.pressure_iterations
        sim.advance_frame()
        steps = max(sim.step_count - steps0, 1)
        f = sim.frame()
        speed = f.point_data["speed"]
        error = hydrostatic_bulk(f, d, rho0, g)[2]
        rows.append({"time": f.time, "mean_speed": float(speed.mean()), "max_speed": float(speed.max()), "pressure_error": error,
                     "steps": steps, "iterations_per_step": (sim.stats.pressure_iterations - iters0) / steps})
    return {"solver": method, "overrides": overrides, "particles": sim.particle_count, "spacing": d, "wall_seconds": time.perf_counter() - t0,
            "steps": sim.step_count, "frames": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="JSON file to write")
    ap.add_argument("--solvers", default="pcisph,wcsph,dfsph", help="comma-separated solver.method values")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="extra scene override for every solver")
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    results = [run(m, args.set) for m in args.solvers.split(",")]
    record = {"case": "hydrostatic.toml with nu = 1e-6, 2 s", "commit": commit, "machine": platform.processor() or platform.machine(),
              "cpu_count": __import__("os").cpu_count(), "results": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    print(f"{'solver':8} {'t [s]':>6} {'mean |u| [mm/s]':>16} {'max |u| [mm/s]':>15} {'pressure error':>15} {'wall [s]':>9}")
    for r in results:
        last = r["frames"][-1]
        print(f"{r['solver']:8} {last['time']:6.2f} {1e3 * last['mean_speed']:16.1f} {1e3 * last['max_speed']:15.0f} "
              f"{100 * last['pressure_error']:14.2f}% {r['wall_seconds']:9.1f}")


if __name__ == "__main__":
    main()
