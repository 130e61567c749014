"""Cost of instant-kernel generation (parallel Poisson-disk sampling, Section 4.3) against particle count.

    turbsph bench poisson [--sizes 24k,48k,96k,192k] [--device cpu] [--repeats 5] [--json FILE]

Scales the dam break's spacing to each particle count (the kernel radius h_L = 3H and the sampler's
cells scale with it, as in a real run), builds the simulation, and times
``InstantKernels.regenerate`` (mark voxels, 2 rounds x 27 phases of dart throwing, compaction, kernel
volumes) after one untimed call, synchronised; the median of ``--repeats`` calls. O(N) means the time
per particle stays flat. Imports no VTK.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time

DEFAULT_SCENE = "sample_scenes/dam_break.toml"


def time_generation(scene_path: str, target: int, *, device: str, repeats: int) -> dict:
    """Median wall time of one kernel generation at ``target`` particles."""
    import warp as wp

    from pipelines.bench_speed import spacing_for_count
    from solver.scene import load_scene
    from solver.simulation import Simulation

    spacing, _ = spacing_for_count(scene_path, target)
    sim = Simulation(load_scene(scene_path, [f"particles.spacing={spacing}"]), device=device, graph=False)
    ik = sim.turbulence.kernels
    if ik is None:
        raise ValueError(f"{scene_path}: turbulence.large.k is 0, there are no instant kernels to time")
    s = sim.state
    ik.regenerate(s.x, s.count, seed=0)  # untimed: module load
    times = []
    for r in range(repeats):
        wp.synchronize_device(sim.device)
        t0 = time.perf_counter()
        ik.regenerate(s.x, s.count, seed=r + 1)
        wp.synchronize_device(sim.device)
        times.append(time.perf_counter() - t0)
    seconds = statistics.median(times)
    n = s.count
    return {
        "target": target, "particles": n, "spacing": spacing, "kernels": ik.count, "sampler_cells": ik.sampler.n_cells,
        "seconds": seconds, "ns_per_particle": 1e9 * seconds / n, "all_seconds": times,
        "device": str(sim.device), "device_name": getattr(sim.device, "name", str(sim.device)),
    }


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--scene", default=DEFAULT_SCENE)
    ap.add_argument("--sizes", default="24k,48k,96k,192k", help="particle counts (default 24k,48k,96k,192k)")
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", help="write the rows here (JSON)")


def run_from_args(args) -> int:
    import warp as wp

    wp.config.quiet = True
    from pipelines.bench_speed import parse_sizes
    from solver.simulation import default_device

    try:
        sizes = parse_sizes(args.sizes)
    except ValueError as err:
        print(f"turbsph: error: {err}", file=sys.stderr)
        return 2
    device = args.device or default_device()
    rows = []
    print("| particles | kernels | sampler cells | generation ms | ns / particle | device |")
    print("|---:|---:|---:|---:|---:|---|")
    for target in sizes:
        r = time_generation(args.scene, target, device=device, repeats=max(1, args.repeats))
        r.update(host=platform.node(), warp=wp.config.version, date=time.strftime("%Y-%m-%d"))
        rows.append(r)
        print(f"| {r['particles']:,} | {r['kernels']:,} | {r['sampler_cells']:,} | {1e3 * r['seconds']:.2f} | {r['ns_per_particle']:.0f} | {r['device_name']} |", flush=True)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=1)
    if len(rows) > 1:
        a, b = rows[0], rows[-1]
        print(f"\ncost ratio {b['seconds'] / a['seconds']:.2f} for {b['particles'] / a['particles']:.2f}x the particles "
              f"(linear: equal; per particle {a['ns_per_particle']:.0f} -> {b['ns_per_particle']:.0f} ns)")
    return 0
