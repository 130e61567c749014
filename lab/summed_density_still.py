"""Where the summed-density solvers' still-tank motion comes from: growth from a quiet start, per variant (CPU).

    python lab/summed_density_still.py OUT.json [--variant NAME SOLVER KEY=VALUE ...] ...

The hydrostatic tank (sample_scenes/hydrostatic.toml, water's viscosity, d = 2 cm) with PCISPH's tolerance at 0.1 %
(its start is then quiet: 3 mm/s at 0.1 s instead of the 51 mm/s breathing of the 1 % default). Each variant runs
3 s; per 0.1 s frame it records the mean speed, and at every 0.5 s the mean speed per lattice layer (floor to
surface). Without ``--variant`` it runs the cases that separate the causes: PCISPH as above, at a 4x shorter step,
without gravity, without side walls (x periodic), and DFSPH at its defaults. Prints each row; writes every row.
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
BASE = ["fluid.viscosity=1e-6", "boundary.viscosity=1e-6", "output.frames=30", "output.frame_rate=10", "solver.pcisph.max_density_error=1e-3"]
CASES = [
    ("pcisph", "pcisph"),
    ("pcisph_dt_quarter", "pcisph", "solver.max_dt=5e-4"),
    ("pcisph_no_gravity", "pcisph", "gravity=[0,0,0]"),
    ("pcisph_no_side_walls", "pcisph", 'domain.periodic=["x","z"]'),
    ("dfsph", "dfsph"),
]


def run(name: str, solver: str, overrides: list[str]) -> dict:
    scene = load_scene(REPO / "sample_scenes" / "hydrostatic.toml", [f"solver.method={solver}", *BASE, *overrides])
    sim = Simulation(scene, device="cpu")
    d, t0 = sim.model.spacing, time.perf_counter()
    speeds, layers = [], {}
    for k in range(scene.output.frames):
        sim.advance_frame()
        f = sim.frame()
        speed = f.point_data["speed"]
        speeds.append(float(speed.mean()))
        if (k + 1) % 5 == 0:
            layer = np.clip(np.floor(f.positions[:, 1] / d).astype(int), 0, None)
            layers[f"{f.time:.1f}"] = [float(speed[layer == i].mean()) for i in range(layer.max() + 1) if (layer == i).any()]
    return {"variant": name, "solver": solver, "overrides": overrides, "particles": sim.particle_count, "steps": sim.step_count,
            "wall_seconds": time.perf_counter() - t0, "frame_times": [round(0.1 * (k + 1), 6) for k in range(len(speeds))],
            "mean_speed": speeds, "layer_mean_speed": layers}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="JSON file to write")
    ap.add_argument("--variant", nargs="+", action="append", metavar=("NAME", "SOLVER"), help="a case: name, solver, overrides")
    args = ap.parse_args()
    cases = [tuple(v) for v in args.variant] if args.variant else CASES
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    rows = []
    for name, solver, *overrides in cases:
        r = run(name, solver, list(overrides))
        rows.append(r)
        s = r["mean_speed"]
        print(f"{name:22} mean speed [mm/s] at 0.1 / 0.5 / 1 / 2 / 3 s: " + " / ".join(f"{1e3 * s[i]:.1f}" for i in (0, 4, 9, 19, 29)), flush=True)
        onset = r["layer_mean_speed"].get("1.0")
        if onset:
            print(f"{'':22} at 1 s per layer, floor to surface: " + " ".join(f"{1e3 * v:.1f}" for v in onset), flush=True)
    record = {"case": "hydrostatic.toml, water's viscosity, PCISPH tolerance 0.1 %, 3 s", "commit": commit,
              "machine": platform.processor() or platform.machine(), "date": time.strftime("%Y-%m-%d"), "base_overrides": BASE, "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
