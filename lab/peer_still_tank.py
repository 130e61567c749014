"""Still water in SPlisHSPlasH and in turbsph side by side: a closed tank at rest, water's viscosity, mean speed (CPU).

    python lab/peer_still_tank.py OUT.json [--time 2.0] [--cases sph_dfsph,sph_pcisph,ours_dfsph,ours_pcisph,ours_wcsph]

The tank is 0.4 x 0.6 x 0.24 m (x, y up, z) with water 0.4 m deep filling its floor, d = 2 cm (SPlisHSPlasH:
particle radius 1 cm, Akinci boundary particles, its default cubic kernel, the standard viscosity at nu = 1e-6 on the
fluid and the walls, no XSPH; turbsph: sample_scenes/hydrostatic.toml with walls on every face instead of its
periodic slab, its defaults otherwise). Each case records the mean and largest particle speed every 0.1 s.
SPlisHSPlasH runs in its own process (pysplishsplash, ``pip install pysplishsplash``); each of its cases uses the
solver and tolerances of ``turbsph bench peer`` (pipelines/bench/peer.py). Prints a table; writes every row.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TANK = (0.4, 0.6, 0.24)
DEPTH = 0.4
RADIUS = 0.01
NU = 1.0e-6
OURS = {
    "ours_dfsph": ["solver.method=dfsph"],
    "ours_pcisph": ["solver.method=pcisph"],
    "ours_wcsph": ["solver.method=wcsph"],
}


def sph_child(scene: Path, result: Path, t_end: float) -> None:
    """In its own process: run the scene, sample the fluid's speeds every 0.1 s of simulated time."""
    import pysplishsplash as sph

    base = sph.Exec.SimulatorBase()
    base.init(["peer_still_tank", "--no-gui", "--no-cache", "--stopAt", str(t_end), "--output-dir", str(scene.parent / "out"), str(scene)],
              "peer_still_tank")
    base.initSimulation()
    sim, tm = sph.Simulation.getCurrent(), sph.TimeManager.getCurrent()
    step = sim.getTimeStep()
    iters_id = getattr(type(step), "SOLVER_ITERATIONS", None)
    rows, state = [], {"next": 0.1, "steps": 0, "iterations": 0}

    def on_step():
        state["steps"] += 1
        state["iterations"] += step.getValueInt(iters_id) if iters_id is not None else 0
        if tm.getTime() >= state["next"] - 1e-9:
            fm = sim.getFluidModel(0)
            v = np.array([np.asarray(fm.getVelocity(i)).reshape(3) for i in range(fm.numActiveParticles())])
            s = np.linalg.norm(v, axis=1)
            rows.append({"time": tm.getTime(), "mean_speed": float(s.mean()), "max_speed": float(s.max())})
            state["next"] += 0.1

    t0 = time.perf_counter()
    base.setTimeStepCB(on_step)
    base.runSimulation()
    fm = sim.getFluidModel(0)
    result.write_text(json.dumps({"particles": int(fm.numActiveParticles()), "steps": state["steps"], "wall_seconds": time.perf_counter() - t0,
                                  "iterations_per_step": state["iterations"] / max(state["steps"], 1), "frames": rows}))


def run_sph(name: str, t_end: float, work: Path) -> dict:
    from turbsph.pipelines.bench.peer import GL_DISPATCH, SPH_CASES, sph_scene, unitbox_path

    folder = work / name
    folder.mkdir(parents=True, exist_ok=True)
    scene = folder / "scene.json"
    # the tank as an inverted unit box one radius outside our walls' first layer (the gap 2r), the water block on our lattice
    tank, column = ((0.0, 0.0, 0.0), TANK), ((0.0, 0.0, 0.0), (TANK[0], DEPTH, TANK[2]))
    scene.write_text(json.dumps(sph_scene(SPH_CASES[name], unitbox_path(), 2 * RADIUS, tank=tank, column=column, nu=NU), indent=1))
    result = folder / "result.json"
    env = dict(os.environ, OMP_NUM_THREADS="2", LD_PRELOAD=GL_DISPATCH)  # as turbsph bench peer: the wheel's GL needs it first
    proc = subprocess.run([sys.executable, __file__, "--sph-child", str(scene), str(result), str(t_end)], capture_output=True, text=True, env=env)
    if proc.returncode != 0 or not result.exists():
        return {"case": name, "error": (proc.stdout + proc.stderr)[-800:]}
    return {"case": name, "label": SPH_CASES[name]["label"], **json.loads(result.read_text())}


def run_ours(name: str, t_end: float) -> dict:
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    frames = round(t_end * 10)
    sets = [*OURS[name], "domain.periodic=[]", f"domain.hi=[{TANK[0]},{TANK[1]},{TANK[2]}]", f"fluid_blocks.0.hi=[{TANK[0]},{DEPTH},{TANK[2]}]",
            f"fluid.viscosity={NU}", f"boundary.viscosity={NU}", f"output.frames={frames}", "output.frame_rate=10"]
    sim = Simulation(load_scene(REPO / "sample_scenes" / "hydrostatic.toml", sets), device="cpu")
    rows, t0 = [], time.perf_counter()
    for _ in range(frames):
        sim.advance_frame()
        s = sim.frame().point_data["speed"]
        rows.append({"time": sim.frame().time, "mean_speed": float(s.mean()), "max_speed": float(s.max())})
    return {"case": name, "overrides": sets, "particles": sim.particle_count, "steps": sim.step_count, "wall_seconds": time.perf_counter() - t0,
            "iterations_per_step": sim.stats.pressure_iterations / max(sim.step_count, 1), "frames": rows}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--sph-child":
        sph_child(Path(sys.argv[2]), Path(sys.argv[3]), float(sys.argv[4]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="JSON file to write")
    ap.add_argument("--time", type=float, default=2.0, help="simulated seconds per case (default 2)")
    ap.add_argument("--cases", default="sph_dfsph,sph_pcisph,ours_dfsph,ours_pcisph,ours_wcsph")
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    rows = []
    with tempfile.TemporaryDirectory(prefix="peer_still_") as work:
        for name in args.cases.split(","):
            r = run_sph(name, args.time, Path(work)) if name.startswith("sph_") else run_ours(name, args.time)
            rows.append(r)
            if "error" in r:
                print(f"{name:12} failed: {r['error'][-300:]}", flush=True)
                continue
            f = r["frames"]
            at = {t: 1e3 * min(f, key=lambda x: abs(x["time"] - t))["mean_speed"] for t in (0.1, 0.5, 1.0, 2.0)}
            print(f"{name:12} {r['particles']:6d} particles, {r['iterations_per_step']:.1f} it/step: mean speed [mm/s] at 0.1 / 0.5 / 1 / 2 s: "
                  + " / ".join(f"{at.get(t, float('nan')):.1f}" for t in (0.1, 0.5, 1.0, 2.0)), flush=True)
    record = {"case": f"closed tank {TANK} m, water {DEPTH} m deep, d = {2 * RADIUS} m, nu = {NU}, {args.time} s", "commit": commit,
              "date": time.strftime("%Y-%m-%d"), "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
