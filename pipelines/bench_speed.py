"""Speed benchmark: steps/s and particle-steps/s of a scene on a device, after warm-up, synchronised.

    python -m pipelines.bench_speed SCENE [--device cuda] [--frames 5] [--warmup 1] [--set k=v ...]
        [--profile] [--json FILE] [--label NAME]

Prints one table row per run and writes JSON (device name, particle counts,
steps, seconds, per-pass seconds when --profile). Compilation and the first
frame are excluded (warm-up). Imports no VTK, so it runs where only Warp and
numpy are installed (the GPU machine).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time


def run_benchmark(scene_path: str, *, device: str, frames: int, warmup: int, overrides=(), profile: bool = False) -> dict:
    import warp as wp

    from solver.scene import load_scene
    from solver.simulation import Simulation

    scene = load_scene(scene_path, list(overrides))
    t0 = time.perf_counter()
    sim = Simulation(scene, device=device, profile=profile)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(warmup):
        sim.advance_frame()
    wp.synchronize_device(sim.device)
    warmup_s = time.perf_counter() - t0
    sim.reset_stats()
    t0 = time.perf_counter()
    for _ in range(frames):
        sim.advance_frame()
    wp.synchronize_device(sim.device)
    seconds = time.perf_counter() - t0
    stats = sim.reset_stats()
    n = sim.particle_count
    dev = sim.device
    return {
        "scene": scene.name,
        "method": scene.solver.method,
        "overrides": list(overrides),
        "device": str(dev),
        "device_name": getattr(dev, "name", str(dev)),
        "fluid_particles": n,
        "emitted_particles": sim.sources.emitted if sim.sources.active else None,
        "removed_particles": sim.sources.removed if sim.sources.active else None,
        "boundary_particles": int(len(sim.boundary_x)),
        "frames": frames,
        "steps": stats.steps,
        "simulated_seconds": frames / scene.output.frame_rate,
        "wall_seconds": seconds,
        "seconds_per_frame": seconds / max(frames, 1),
        "steps_per_second": stats.steps / seconds if seconds > 0 else 0.0,
        "particle_steps_per_second": stats.steps * n / seconds if seconds > 0 else 0.0,
        "pressure_iterations_per_step": stats.pressure_iterations / max(stats.steps, 1),
        "pass_seconds": stats.pass_seconds,
        "setup_seconds": setup_s,
        "warmup_seconds": warmup_s,
        "host": platform.node(),
        "python": platform.python_version(),
        "warp": wp.config.version,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pipelines.bench_speed", description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--device", default=None)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--label", default="")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.quiet = True
    from solver.simulation import default_device

    r = run_benchmark(args.scene, device=args.device or default_device(), frames=args.frames, warmup=args.warmup, overrides=args.overrides, profile=args.profile)
    r["label"] = args.label
    print(
        f"| {args.label or r['scene']} | {r['method']} | {r['device_name']} | {r['fluid_particles']:,} | {r['steps']} | "
        f"{r['seconds_per_frame']:.4f} | {r['steps_per_second']:.1f} | {r['particle_steps_per_second']:.3e} | {r['pressure_iterations_per_step']:.2f} |"
    )
    if r["pass_seconds"]:
        total = sum(r["pass_seconds"].values())
        for name, s in sorted(r["pass_seconds"].items(), key=lambda kv: -kv[1]):
            print(f"    {name:24s} {s / max(r['steps'], 1) * 1e3:9.3f} ms/step  {100 * s / total:5.1f} %")
    if args.json:
        with open(args.json, "a") as fh:
            fh.write(json.dumps(r) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
