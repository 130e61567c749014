"""Long-run stability: step a scene N steps and record its energy and health once per frame.

    turbsph bench long-run SCENE [--steps 100000] [--device cuda] [--set KEY=VALUE ...] [--json FILE] [--plot FILE]

Per frame: simulated time, steps so far, particles, kinetic energy [J],
kinetic energy per particle [J], gravitational potential energy [J] (datum:
the domain floor), largest speed [m/s], mean and peak density deviation
(rho/rho0 - 1). The run ends after ``--steps`` steps, or when the solver's
instability detector fires (the message is recorded and the exit status is 3).
Imports no VTK; ``--plot`` needs matplotlib.
"""

from __future__ import annotations

import argparse
import time

from .common import (
    EXIT_CASE_FAILED,
    EXIT_OK,
    bad_input,
    check_scene,
    fluid_energies,
    hardware,
    log,
    markdown_table,
    resolve_device,
    scene_argument,
    source_version,
    write_json,
)


def long_run(scene_path: str, *, steps: int, device: str, overrides=(), max_wall_seconds: float | None = None, log=None, checkpoint=None) -> dict:
    """Run ``scene_path`` for at least ``steps`` steps (whole frames); per-frame energy and health records.

    ``max_wall_seconds`` ends the run early (outcome 'wall limit'); ``checkpoint(result)`` is called every 100 frames
    with the result so far, so a run cut off from outside keeps its records.
    """
    import numpy as np
    import warp as wp

    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation, SimulationError

    scene = load_scene(scene_path, list(overrides))
    sim = Simulation(scene, device=device)
    mass = sim.model.mass
    rho0 = sim.model.rest_density
    g = np.asarray(scene.gravity, dtype=np.float64)
    floor = np.asarray(scene.domain.lo, dtype=np.float64)
    records, outcome, message = [], "completed", None
    t0 = time.perf_counter()

    def record(frame_index: int) -> None:
        f = sim.frame()
        kinetic, potential = fluid_energies(f, mass=mass, gravity=g, datum=floor)
        rho = f.point_data["density"].astype(np.float64)
        n = len(rho)
        dev = rho / rho0 - 1.0 if n else np.zeros(1)
        peak = int(np.argmax(dev))
        records.append({
            "frame": frame_index, "time": sim.time, "steps": sim.stats.steps, "particles": n,
            "kinetic_energy": kinetic, "kinetic_energy_per_particle": kinetic / max(n, 1),
            "potential_energy": potential,
            "max_speed": float(np.linalg.norm(f.point_data["velocity"].astype(np.float64), axis=1).max()) if n else 0.0,
            "mean_density_deviation": float(dev.mean()), "max_density_deviation": float(dev.max()),
            # where the largest compression is: particle id and position [m] (None without particles)
            "max_density_id": int(f.point_data["id"][peak]) if n else None,
            "max_density_position": [float(v) for v in f.positions[peak]] if n else None,
            "wall_seconds": time.perf_counter() - t0,
        })

    def result() -> dict:
        return {
            "benchmark": "long_run", "scene": scene.name, "scene_path": scene_path, "overrides": list(overrides),
            "method": scene.solver.method, "device": str(sim.device), "device_name": getattr(sim.device, "name", str(sim.device)),
            "target_steps": steps, "steps": sim.stats.steps, "frames": frame_index, "simulated_seconds": sim.time,
            "wall_seconds": time.perf_counter() - t0, "outcome": outcome, "message": message, "records": records,
            "date": time.strftime("%Y-%m-%d"),
        }

    record(0)
    frame_index = 0
    try:
        while sim.stats.steps < steps:
            if max_wall_seconds is not None and time.perf_counter() - t0 > max_wall_seconds:
                outcome = "wall limit"
                break
            sim.advance_frame()
            frame_index += 1
            record(frame_index)
            if frame_index % 100 == 0 and checkpoint is not None:
                checkpoint(result())
            if log and frame_index % 100 == 0:
                r = records[-1]
                log(f"frame {frame_index}  step {r['steps']:,}  t={r['time']:.2f} s  {r['particles']:,} particles  "
                    f"KE {r['kinetic_energy']:.4g} J  max speed {r['max_speed']:.3g} m/s  {r['wall_seconds']:.0f} s wall")
    except SimulationError as err:
        outcome, message = "detector", str(err)
    wp.synchronize_device(sim.device)
    return result()


def plot_long_runs(results: list[dict], path: str) -> None:
    """Kinetic energy per particle and largest speed against simulated time, one line per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for r in results:
        t = [rec["time"] for rec in r["records"]]
        label = f"{r['scene']} {r.get('label', '')} ({r['steps']:,} steps, {r['outcome']})".replace("  ", " ")
        axes[0].plot(t, [rec["kinetic_energy_per_particle"] for rec in r["records"]], label=label, lw=1)
        axes[1].plot(t, [rec["max_speed"] for rec in r["records"]], label=label, lw=1)
    axes[0].set_ylabel("kinetic energy / particle [J]")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("largest speed [m/s]")
    axes[1].set_xlabel("simulated time [s]")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("scene", help="scene file, e.g. sample_scenes/dam_break.toml")
    ap.add_argument("--steps", type=int, default=100_000, help="steps to run (whole frames; default 100000)")
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="scene override, e.g. emitters.0.stop=1000")
    ap.add_argument("--label", default="", help="name of this run in the JSON and the plot")
    ap.add_argument("--max-wall-seconds", type=float, default=None, help="stop after this much wall time (outcome 'wall limit')")
    ap.add_argument("--json", help="write the result here (JSON; rewritten every 100 frames)")
    ap.add_argument("--plot", help="write a PNG of energy and speed against time (needs matplotlib)")


def run(args) -> int:
    """``turbsph bench long-run``; exit 3 when the detector fired."""
    if args.steps < 1:
        raise bad_input("--steps must be at least 1")
    device = resolve_device(args.device)
    scene = scene_argument(args.scene)
    check_scene(scene, args.overrides)
    extra = {"label": args.label, "hardware": hardware(device), "source": source_version()}

    def save(result: dict) -> None:
        result.update(extra)
        if args.json:
            write_json(args.json, result)

    r = long_run(scene, steps=args.steps, device=device, overrides=args.overrides,
                 max_wall_seconds=args.max_wall_seconds, log=log, checkpoint=save)
    save(r)
    last = r["records"][-1]
    kes = [rec["kinetic_energy_per_particle"] for rec in r["records"][1:]] or [0.0]
    print(markdown_table(
        ["scene", "label", "outcome", "steps", "frames", "simulated s", "wall s", "device", "max KE/particle [J]", "last KE/particle [J]",
         "largest speed [m/s]"],
        [[r["scene"], args.label, r["outcome"], f"{r['steps']:,}", r["frames"], f"{r['simulated_seconds']:.2f}", f"{r['wall_seconds']:.0f}",
          r["device_name"], f"{max(kes):.3g}", f"{last['kinetic_energy_per_particle']:.3g}",
          f"{max(rec['max_speed'] for rec in r['records']):.3g}"]], "lllrrrrlrrr"))
    if r["message"]:
        print(r["message"])
    if args.plot:
        plot_long_runs([r], args.plot)
    return EXIT_CASE_FAILED if r["outcome"] == "detector" else EXIT_OK
