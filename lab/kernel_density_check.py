"""The SPH kernel and the WCSPH density on their known answers: still water, Poiseuille flow, the 2D vortex (CPU).

    python lab/kernel_density_check.py docs/benchmarks/cpu/kernel_density_check.json [--quick]

Three groups of runs, each row a scene-override set:
  lattice    a fully periodic 10^3 box at rest under a uniform 4000 Pa (the bottom of the 0.4 m tank), its simple-cubic
             lattice nudged by 1e-3 d: the mean speed after 0.3 s (0 would be a stable lattice), per kernel;
  still      the hydrostatic tank with water's viscosity for 2 s (lab/still_tank.py): mean and largest speed, bulk
             pressure error, per solver and kernel (WCSPH on the continuity density with delta-SPH);
  laminar    Poiseuille start-up at 20 layers (Re 20) and the 2D Taylor-Green vortex at L/40 (Re 100), per kernel and
             WCSPH density.
Prints each row as it finishes; writes every row with the machine and the commit. --quick: 0.5 s tanks, no laminar rows.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "lab"))

from still_tank import run as run_still  # noqa: E402
from turbsph.pipelines import validation as v  # noqa: E402
from turbsph.solver.scene import scene_from_dict  # noqa: E402
from turbsph.solver.simulation import Simulation  # noqa: E402

KERNELS = ("cubic_spline", "wendland_c2")


def lattice_row(kernel: str, t_end: float = 0.3, pressure: float = 4000.0) -> dict:
    """Mean speed of a nudged simple-cubic lattice under a uniform pressure (no gravity, fully periodic, WCSPH)."""
    box = [0.2, 0.2, 0.2]
    scene = scene_from_dict({
        "name": "lattice", "gravity": [0.0, 0.0, 0.0],
        "domain": {"lo": [0.0, 0.0, 0.0], "hi": box, "periodic": ["x", "y", "z"], "walls": False},
        "particles": {"spacing": 0.02, "kernel": kernel},
        "fluid": {"rest_density": 1000.0, "viscosity": 1e-6},
        "fluid_blocks": [{"lo": [0.0, 0.0, 0.0], "hi": box}],
        "solver": {"method": "wcsph", "wcsph": {"speed_of_sound": 28.0, "background_pressure": pressure,
                                               "clamp_negative_pressure": False, "tensile_correction": 0.0}},
        "output": {"frames": 1, "frame_rate": 1.0 / t_end},
    })
    sim = Simulation(scene, device="cpu")
    s, n, d = sim.state, sim.particle_count, sim.model.spacing
    x = s.x.numpy()
    x[:n] += np.random.default_rng(1).normal(scale=1e-3 * d, size=(n, 3)).astype(np.float32)
    s.x.assign(x)
    t0 = time.perf_counter()
    sim.advance_frame()
    speed = np.linalg.norm(s.v_half.numpy()[:n], axis=1)
    return {"group": "lattice", "kernel": kernel, "pressure": pressure, "time": t_end, "mean_speed": float(speed.mean()),
            "max_speed": float(speed.max()), "wall_seconds": time.perf_counter() - t0}


def still_row(method: str, kernel: str, frames: int) -> dict:
    r = run_still(method, [f"particles.kernel={kernel}", f"output.frames={frames}"])
    last = r["frames"][-1]
    return {"group": "still", "solver": method, "kernel": kernel, "time": last["time"], "mean_speed": last["mean_speed"],
            "max_speed": last["max_speed"], "pressure_error": last["pressure_error"], "steps": r["steps"],
            "wall_seconds": r["wall_seconds"], "frames": r["frames"]}


def laminar_rows(kernel: str, density: str) -> list[dict]:
    extra = [f"particles.kernel={kernel}", f"solver.wcsph.density={density}"]
    p = v.run_poiseuille(v.poiseuille_overrides(0.05) + extra, warmup=True)
    d = 1.0 / 40
    z = 5 * d
    tgv = v.run_taylor_green([f"particles.spacing={d!r}", f"domain.hi=[1.0, 1.0, {z!r}]", f"fluid_blocks.0.hi=[1.0, 1.0, {z!r}]",
                              "output.frame_rate=10", *extra], t_end=0.5, warmup=True)
    return [{"group": "laminar", "case": "poiseuille_20_layers", "kernel": kernel, "density": density,
             **{k: p[k] for k in ("l2_end", "umax_error_end", "steps", "wall_seconds")}},
            {"group": "laminar", "case": "taylor_green_2d_L40", "kernel": kernel, "density": density,
             **{k: tgv[k] for k in ("decay_rate_error", "ke_error_end", "l1_end", "steps", "wall_seconds")}}]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--groups", default="lattice,still,laminar")
    args = ap.parse_args()
    groups = args.groups.split(",")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    rows = []

    def keep(row):
        rows.append(row)
        print({k: (round(x, 5) if isinstance(x, float) else x) for k, x in row.items() if k != "frames"}, flush=True)

    if "lattice" in groups:
        for kernel in KERNELS:
            keep(lattice_row(kernel))
    if "still" in groups:
        frames = 5 if args.quick else 20
        for kernel in KERNELS:
            for method in ("wcsph", "pcisph", "dfsph"):
                keep(still_row(method, kernel, frames))
    if "laminar" in groups and not args.quick:
        for kernel in KERNELS:
            for density in ("continuity", "summation"):
                for row in laminar_rows(kernel, density):
                    keep(row)
    record = {"commit": commit, "machine": platform.processor() or platform.machine(), "platform": platform.platform(),
              "date": time.strftime("%Y-%m-%d"), "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
