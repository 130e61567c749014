"""Instant-kernel generation (parallel Poisson-disk sampling, Section 4.3): its cost against particle count.

    turbsph bench poisson [--sizes 24k,48k,96k,192k] [--device cpu] [--repeats 5] [--json FILE]

Scales the dam break's spacing to each particle count (the kernel radius h_L = 3H and the sampler's
cells scale with it, as in a real run), builds the simulation, and times
:meth:`Simulation.regenerate_instant_kernels` (mark voxels, 2 rounds x 27 phases of dart throwing,
compaction, kernel volumes) after one untimed call, synchronised; the median of ``--repeats`` calls.
O(N) means the time per particle stays flat. Imports no VTK.
"""

from __future__ import annotations

import argparse
import statistics
import time

from .common import (
    bad_input,
    check_scene,
    exit_status,
    hardware,
    markdown_table,
    parse_sizes,
    resolve_device,
    scene_argument,
    source_version,
    spacing_for_count,
    write_json,
)

DEFAULT_SCENE = "sample_scenes/dam_break.toml"


def time_generation(scene_path, target: int, *, device: str, repeats: int) -> dict:
    """Median wall time of one kernel generation at ``target`` particles."""
    import warp as wp

    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    spacing, _ = spacing_for_count(scene_path, target)
    sim = Simulation(load_scene(scene_path, [f"particles.spacing={spacing}"]), device=device, graph=False)
    if sim.instant_kernels is None:
        raise bad_input(f"{scene_path}: turbulence.large.k is 0, there are no instant kernels to time")
    sim.regenerate_instant_kernels(seed=0)  # untimed: module load
    times = []
    for r in range(repeats):
        wp.synchronize_device(sim.device)
        t0 = time.perf_counter()
        sim.regenerate_instant_kernels(seed=r + 1)
        wp.synchronize_device(sim.device)
        times.append(time.perf_counter() - t0)
    seconds = statistics.median(times)
    n = sim.particle_count
    ik = sim.instant_kernels
    return {
        "target": target, "particles": n, "spacing": spacing, "kernels": ik.count, "sampler_cells": ik.sampler.n_cells,
        "seconds": seconds, "ns_per_particle": 1e9 * seconds / n, "all_seconds": times,
        "device": str(sim.device), "device_name": getattr(sim.device, "name", str(sim.device)),
    }


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--scene", default=DEFAULT_SCENE, help=f"scene to scale, with a large scale (default {DEFAULT_SCENE}, installed with turbsph)")
    ap.add_argument("--sizes", default="24k,48k,96k,192k", help="particle counts (default 24k,48k,96k,192k)")
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    ap.add_argument("--repeats", type=int, default=5, help="timed generations per size; the median is reported (default 5)")
    ap.add_argument("--json", help="write the rows and the hardware here (JSON)")


def run(args) -> int:
    """``turbsph bench poisson``."""
    device = resolve_device(args.device)
    scene = scene_argument(args.scene)
    check_scene(scene)
    sizes = parse_sizes(args.sizes)
    if args.repeats < 1:
        raise bad_input(f"--repeats {args.repeats}: must be >= 1")
    result = {"benchmark": "poisson", "hardware": hardware(device), "source": source_version(), "date": time.strftime("%Y-%m-%d"),
              "scene": str(args.scene), "rows": []}
    rows = result["rows"]
    for target in sizes:
        rows.append(time_generation(scene, target, device=device, repeats=args.repeats))
        if args.json:
            write_json(args.json, result)
    print(markdown_table(
        ["particles", "kernels", "sampler cells", "generation ms", "ns / particle", "device"],
        [[f"{r['particles']:,}", f"{r['kernels']:,}", f"{r['sampler_cells']:,}", f"{1e3 * r['seconds']:.2f}", f"{r['ns_per_particle']:.0f}",
          r["device_name"]] for r in rows], "rrrrrl"))
    if len(rows) > 1:
        a, b = rows[0], rows[-1]
        print(f"\ncost ratio {b['seconds'] / a['seconds']:.2f} for {b['particles'] / a['particles']:.2f}x the particles "
              f"(linear: equal; per particle {a['ns_per_particle']:.0f} -> {b['ns_per_particle']:.0f} ns)")
    return exit_status(0)
