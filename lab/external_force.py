"""Where f_ext enters: ``turbulence.external_force`` after_solve against before_solve on one scene (CPU).

    python lab/external_force.py OUT.json [--scene sample_scenes/quick.toml] [--frames 40] [--set KEY=VALUE ...]

Per mode and frame: PCISPH iterations per step, the largest mean compression after a solve, the kinetic energy per
unit mass and the mean speed. The scene's own turbulence settings (quick.toml has none: the method of dam_break.toml
is switched on here). Prints a table of the last frame and the means over the run; writes every row.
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
METHOD = ["turbulence.hermite=true", "turbulence.large.k=0.5", "turbulence.normal.k=1", "turbulence.small.k=0.05"]


def run(scene_path: str, mode: str, frames: int, overrides: list[str]) -> dict:
    sim = Simulation(load_scene(scene_path, [*METHOD, f"turbulence.external_force={mode}", *overrides]), device="cpu")
    rows, t0 = [], time.perf_counter()
    for _ in range(frames):
        sim.advance_frame()
        st = sim.reset_stats()
        speed = np.linalg.norm(sim.frame().point_data["velocity"], axis=1)
        rows.append({"time": sim.time, "iterations_per_step": st.pressure_iterations / max(st.steps, 1), "max_mean_compression": st.max_density_error,
                     "kinetic_energy_per_kg": float(0.5 * (speed**2).mean()), "mean_speed": float(speed.mean())})
    return {"mode": mode, "particles": sim.particle_count, "steps": sim.step_count, "wall_seconds": time.perf_counter() - t0, "frames": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--scene", default=str(REPO / "sample_scenes" / "quick.toml"))
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    results = [run(args.scene, mode, args.frames, args.set) for mode in ("after_solve", "before_solve")]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    Path(args.out).write_text(json.dumps({"scene": args.scene, "overrides": args.set, "commit": commit, "machine": platform.processor() or platform.machine(),
                                          "results": results}, indent=1) + "\n")
    print(f"{'mode':13} {'iter/step':>9} {'worst compression':>17} {'mean KE [J/kg]':>14} {'KE at end':>10} {'wall [s]':>8}")
    for r in results:
        f = r["frames"]
        print(f"{r['mode']:13} {np.mean([x['iterations_per_step'] for x in f]):9.2f} {max(x['max_mean_compression'] for x in f):17.5f} "
              f"{np.mean([x['kinetic_energy_per_kg'] for x in f]):14.4f} {f[-1]['kinetic_energy_per_kg']:10.4f} {r['wall_seconds']:8.1f}")


if __name__ == "__main__":
    main()
