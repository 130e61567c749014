"""The 3D Taylor-Green vortex (Re 1600) per WCSPH density, kernel and step (CPU): what loses the energy.

    python lab/tgv3d_density.py docs/benchmarks/cpu/tgv3d_density.json [--n 16]

sample_scenes/taylor_green_3d.toml at n^3 to t = 3 against the spectral DNS (pipelines/validation.py): the mean energy
error over the frames, E(t_end) / E_DNS - 1 and the frames' E(t), per override set. Prints each row; writes every row.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path

from turbsph.pipelines import validation as v
from turbsph.solver.health import SimulationError

REPO = Path(__file__).resolve().parents[1]
VARIANTS = {
    "default (continuity density, delta-SPH, Wendland C2)": [],
    "continuity, rate_gradient = lattice (1/M)": ['solver.wcsph.rate_gradient="lattice"'],
    "continuity, no density diffusion": ["solver.wcsph.density_diffusion=0.0"],
    "continuity, no shifting": ["solver.particle_shifting=0.0"],
    "continuity, CFL 0.2": ["solver.cfl=0.2"],
    "continuity, c = 20": ["solver.wcsph.speed_of_sound=20.0"],
    "continuity, cubic spline": ['particles.kernel="cubic_spline"'],
    "summation density": ['solver.wcsph.density="summation"'],
    "summation density, cubic spline": ['solver.wcsph.density="summation"', 'particles.kernel="cubic_spline"'],
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--n", type=int, default=16)
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    rows = []
    for name, overrides in VARIANTS.items():
        t0 = time.perf_counter()
        try:
            r = v.run_taylor_green_3d(v.taylor_green_3d_overrides(args.n) + overrides, t_end=3.0)
        except SimulationError as e:  # an unstable variant is a result
            rows.append({"variant": name, "overrides": overrides, "n": args.n, "status": "unstable", "message": str(e)})
            print(f"{name:55} unstable: {e}", flush=True)
            continue
        rows.append({"variant": name, "overrides": overrides, "n": args.n, "status": "ok", "wall_seconds": time.perf_counter() - t0,
                     **{k: r[k] for k in ("energy_error_mean", "energy_error_end", "dissipation_ratio", "times", "energy") if k in r}})
        print(f"{name:55} mean |E/E_DNS - 1| {100 * r['energy_error_mean']:5.1f} %  E(3)/E_DNS - 1 {100 * r['energy_error_end']:+6.1f} %", flush=True)
    Path(args.out).write_text(json.dumps({"case": f"taylor_green_3d.toml at {args.n}^3, t <= 3", "commit": commit, "machine": platform.platform(),
                                          "date": time.strftime("%Y-%m-%d"), "rows": rows}, indent=1) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
