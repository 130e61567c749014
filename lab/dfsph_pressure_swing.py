"""DFSPH's pressure from one step to the next in the still tank (CPU): the density solve's iterations and the bulk
pressure error of each of 12 consecutive steps after 1.4 s.

    python lab/dfsph_pressure_swing.py OUT.json [--set KEY=VALUE ...] [--variant NAME KEY=VALUE ...]

The sample tank (hydrostatic.toml, d = 2 cm) with water's viscosity, on the surface-carried and on the summed density;
the bulk error is lab/still_tank.py's (mean |p - rho0 g (H - y)| over the bulk / rho0 g H) of the pressure the step's
solve left. Each --variant is a name and its overrides (the first, "default", has none); prints a line per variant
and density, writes every number.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
from pathlib import Path

from still_tank import WATER, hydrostatic_bulk
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]


def swing(overrides: list[str], density: str) -> dict:
    scene = load_scene(REPO / "sample_scenes" / "hydrostatic.toml", ["solver.method=dfsph", *WATER, f"solver.dfsph.density={density}", *overrides])
    sim = Simulation(scene, device="cpu")
    for _ in range(14):
        sim.advance_frame()
    iterations, errors = [], []
    for _ in range(12):
        sim.step()
        f = sim.frame()
        iterations.append(sim.pressure.last[0])
        errors.append(hydrostatic_bulk(f, sim.model.spacing, sim.model.rest_density, 9.81)[2])
    return {"density": density, "overrides": overrides, "time": sim.time, "iterations": iterations, "bulk_pressure_error": errors}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--variant", nargs="+", action="append", default=[], metavar="NAME KEY=VALUE", help="a named set of overrides")
    args = ap.parse_args()
    variants = [("default", [])] + [(v[0], v[1:]) for v in args.variant]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    rows = []
    for name, overrides in variants:
        for density in ("surface_carried", "summation"):
            r = {"variant": name, **swing(overrides, density)}
            rows.append(r)
            e = [100 * x for x in r["bulk_pressure_error"]]
            print(f"{name:28s} {density:16s} iterations {min(r['iterations'])}-{max(r['iterations'])}  bulk error {min(e):.2f}-{max(e):.2f} % "
                  f"(mean {sum(e) / len(e):.2f} %)", flush=True)
    Path(args.out).write_text(json.dumps({"case": "hydrostatic.toml, DFSPH, water, 12 steps after 1.4 s", "commit": commit,
                                          "machine": platform.processor() or platform.machine(), "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
