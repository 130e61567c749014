"""The drift's wall net (solver/advection.py) over the shipped scenes and the suite's blow-up settings (CPU): per frame the
particle-steps it stopped at a wall's first layer, the largest speed and the lowest particle; how each run ended.

    python docs/benchmarks/cpu/wall_net/wall_net_probe.py OUT.json [CASE ...]

Cases: the quick dam break (PCISPH, DFSPH, WCSPH; 1 s), the dam break (PCISPH, 1 s), the stream (conventional and the
scene's method, 2 s at its 50 frames/s; conventional at 10 frames/s, the frame rate whose step sequence drove a particle
through the floor at the sphere's foot before the net), and the blow-up settings of tests/test_cli.py and
tests/test_stability.py (WCSPH at c = 0.5 / 1 m/s, CFL 1; PCISPH with Akinci's walls at 3 cm, CFL 1).
"""
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from turbsph.solver.advection import FLAG_NETTED
from turbsph.solver.health import SimulationError
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[4]
CONV = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0"]
BLOWUP = ['solver.method="wcsph"', "solver.cfl=1.0", "solver.max_dt=0.05"]
CASES = {  # name: (scene, overrides, simulated seconds)
    "quick_pcisph": ("quick.toml", [], 1.0),
    "quick_dfsph": ("quick.toml", ["solver.method=dfsph"], 1.0),
    "quick_wcsph": ("quick.toml", ["solver.method=wcsph"], 1.0),
    "dam_break_pcisph": ("dam_break.toml", [], 1.0),
    "stream_conventional": ("stream.toml", CONV, 2.0),
    "stream_method": ("stream.toml", [], 2.0),
    "stream_conventional_10fps": ("stream.toml", [*CONV, "output.frame_rate=10", "output.frames=100"], 1.2),
    "blowup_wcsph_c0.5": ("quick.toml", [*BLOWUP, "solver.wcsph.speed_of_sound=0.5"], 0.48),
    "blowup_wcsph_c1": ("quick.toml", [*BLOWUP, "solver.wcsph.speed_of_sound=1.0"], 0.48),
    "blowup_pcisph_akinci_cfl1": ("quick.toml", ['solver.method="pcisph"', "solver.max_dt=1.0", *CONV, "particles.spacing=0.03",
                                                 'boundary.pressure="akinci"', "solver.cfl=1.0"], 0.2),
}


def run(name):
    scene_file, overrides, seconds = CASES[name]
    scene = load_scene(REPO / "sample_scenes" / scene_file, overrides)
    frames = int(round(seconds * scene.output.frame_rate))
    sim = Simulation(scene, device="cpu")
    floor = scene.domain.lo[1]
    rows, before, message, t0 = [], 0, None, time.perf_counter()
    try:
        for _ in range(frames):
            sim.advance_frame()
            f = sim.frame()
            inside = f.positions[:, 0] >= scene.domain.lo[0]  # the stream's outflow falls below the floor past x-
            rows.append({"frame": f.index, "time": round(f.time, 6), "wall_net": f.field_data["wall_net"], "particles": f.particle_count,
                         "max_speed": round(float(f.point_data["speed"].max()), 3),
                         "lowest_inside_over_spacing": round(float((f.positions[inside, 1].min() - floor) / scene.particles.spacing), 3)})
    except SimulationError as err:
        message = str(err)
    total = int(sim.state.flags.numpy()[FLAG_NETTED])
    out = {"case": name, "scene": scene_file, "overrides": overrides, "frames_done": sim.frame_index, "steps": sim.step_count,
           "wall_net_total": total, "frames_with_net": sum(r["wall_net"] > 0 for r in rows),
           "max_speed": max((r["max_speed"] for r in rows), default=None), "ended": message or "all frames",
           "wall_seconds": round(time.perf_counter() - t0, 1), "per_frame": rows}
    print(f"{name}: {out['frames_done']} frames, {out['steps']} steps, netted {total} in {out['frames_with_net']} frames, "
          f"max speed {out['max_speed']} m/s, {out['wall_seconds']} s: {out['ended']}", flush=True)
    return out


if __name__ == "__main__":
    target = Path(sys.argv[1])
    names = sys.argv[2:] or list(CASES)
    results = [run(n) for n in names]
    target.write_text(json.dumps({"machine": f"{platform.node()} {platform.processor() or platform.machine()}, CPU",
                                  "command": "python docs/benchmarks/cpu/wall_net/wall_net_probe.py " + " ".join(sys.argv[1:]),
                                  "cases": results}, indent=1))
