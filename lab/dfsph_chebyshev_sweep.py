"""DFSPH's Chebyshev semi-iteration (solver.dfsph.chebyshev) against plain Jacobi on the shipped scenes (CPU): does it
stay stable where the default does, and what does it save?

    python lab/dfsph_chebyshev_sweep.py OUT.json [--rho 0.9] [--cases NAME,...] [--with KEY=VALUE ...]

Each case runs DFSPH (conventional: Hermite and every scale off) twice, plain and with the semi-iteration at rho, on
the same scene and overrides (``--with``: more overrides for the semi-iteration's run, e.g. a tighter tolerance): wall and CPU seconds, steps, pressure iterations a step, the largest speed over the
frames, the wall net's count and how the run ended. Cases: the stream (emitters, obstacles, the summation density;
2 s), SPHERIC Test 2 (the MARIN dam break with a box, 30 mm; 1 s) and the dam break with the method on (1 s).
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from turbsph.solver.health import SimulationError
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
CONVENTIONAL = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0"]
CASES = {  # name: (scene, overrides, simulated seconds)
    "stream": ("stream.toml", CONVENTIONAL, 2.0),
    "spheric_test2": ("spheric_test2.toml", CONVENTIONAL, 1.0),
    "dam_break_method": ("dam_break.toml", [], 1.0),
}


def run(scene_file: str, overrides: list, seconds: float) -> dict:
    scene = load_scene(REPO / "sample_scenes" / scene_file, ["solver.method=dfsph", *overrides])
    frames = int(round(seconds * scene.output.frame_rate))
    sim = Simulation(scene, device="cpu")
    steps = iterations = 0
    vmax, ended = 0.0, "all frames"
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        for _ in range(frames):
            sim.advance_frame()
            st = sim.reset_stats()
            steps, iterations = steps + st.steps, iterations + st.pressure_iterations
            vmax = max(vmax, float(sim.frame().point_data["speed"].max()))
    except SimulationError as err:
        ended = str(err)
    return {"frames_done": sim.frame_index, "frames": frames, "steps": steps, "iterations_per_step": iterations / max(steps, 1),
            "max_speed": round(vmax, 3), "wall_net": sim.health.wall_net_total, "ended": ended,
            "wall_seconds": round(time.perf_counter() - w0, 1), "cpu_seconds": round(time.process_time() - c0, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out")
    ap.add_argument("--rho", type=float, default=0.9)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--with", dest="extra", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    rows = []
    for name in args.cases.split(","):
        scene_file, overrides, seconds = CASES[name]
        semi = " ".join([f"chebyshev {args.rho:g}", *args.extra])
        base = ["solver.dfsph.max_density_error=1e-3"]  # plain Jacobi's default tolerance, for both unless --with sets another
        for label, extra in (("plain", [*base, "solver.dfsph.chebyshev=0"]), (semi, [*base, f"solver.dfsph.chebyshev={args.rho!r}", *args.extra])):
            r = {"case": name, "variant": label, **run(scene_file, [*overrides, *extra], seconds)}
            rows.append(r)
            print(f"{name:18s} {label:40s} frames {r['frames_done']}/{r['frames']} steps {r['steps']} it/step {r['iterations_per_step']:.2f} "
                  f"max speed {r['max_speed']} m/s wall net {r['wall_net']} wall {r['wall_seconds']} s: {r['ended']}", flush=True)
    Path(args.out).write_text(json.dumps({"machine": f"{platform.node()}, {platform.machine()}, CPU", "rho": args.rho,
                                          "command": "python lab/dfsph_chebyshev_sweep.py " + " ".join(__import__("sys").argv[1:]),
                                          "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
