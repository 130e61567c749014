"""Where a frame's time goes beyond its steps: a lab measurement (docs/lab/log.md, "frame phases").

    python lab/frame_phases.py --sizes 24k,1M --json phases.json      # from the repository root, on a GPU


For the dam break with the full method at each size: the synchronised wall time of whole frames, of
their steps (timed steps, ``run_steps``), of the per-frame work (cell sorting, instant-kernel
regeneration split into the Poisson-disk sampler, the count read, the kernel grid build and the kernel
volumes) and of the same sampler replayed as a captured CUDA graph (an experiment: the solver does not
capture it). One JSON record per size. It reaches into the sampler's internals (the solver
offers no public handle on them), which is why it is lab code and not a ``turbsph bench`` subcommand.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _timed(fn, device, repeats: int) -> float:
    import warp as wp

    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    wp.synchronize_device(device)
    return 1e3 * (time.perf_counter() - t0) / repeats


def measure(size: int, device: str, frames: int) -> dict:
    import warp as wp

    from turbsph.pipelines.bench.common import sample_scene, spacing_for_count
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    scene = sample_scene("dam_break.toml")
    spacing, _ = spacing_for_count(scene, size)
    sim = Simulation(load_scene(scene, [f"particles.spacing={spacing}"]), device=device)
    dev = sim.device
    for _ in range(3):  # kernels loaded, graphs captured
        sim.advance_frame()
    wp.synchronize_device(dev)
    steps_before = sim.stats.steps
    t0 = time.perf_counter()
    for _ in range(frames):
        sim.advance_frame()
    wp.synchronize_device(dev)
    frame_ms = 1e3 * (time.perf_counter() - t0) / frames
    steps_per_frame = (sim.stats.steps - steps_before) / frames
    ik = sim.instant_kernels
    x, n = sim.state.x, sim.particle_count  # the sampler takes the position array itself
    rec = {
        "device_name": getattr(dev, "name", str(dev)), "particles": n, "graph": sim.use_graph, "frames": frames,
        "frame_ms": frame_ms, "steps_per_frame": steps_per_frame,
        "sort_ms": _timed(sim.sort_particles, dev, 5),
        "regenerate_ms": _timed(lambda: sim.regenerate_instant_kernels(seed=7), dev, 5),
        "sampler_ms": _timed(lambda: ik.sampler.sample(x, n, seed=7), dev, 5),
        "kernel_count": ik.count,
    }
    t0 = time.perf_counter()
    ik.sampler.sample(x, n, seed=7)
    rec["sampler_host_ms"] = 1e3 * (time.perf_counter() - t0)  # launches issued, not waited for
    rec["count_read_ms"] = _timed(lambda: int(ik.sampler.count.numpy()[0]), dev, 5)
    rec["kernel_grid_build_ms"] = _timed(lambda: ik.grid.build(ik.sampler.samples[: ik.count], ik.radius), dev, 5)
    sim.begin_free_run()
    sim.run_steps(3)
    rec["step_ms"] = _timed(lambda: sim.run_steps(1), dev, 20)
    if dev.is_cuda:
        try:
            wp.capture_begin(dev)
            try:
                ik.sampler.sample(x, n, seed=7)
            finally:
                graph = wp.capture_end(dev)
            rec["sampler_graph_ms"] = _timed(lambda: wp.capture_launch(graph), dev, 10)
        except Exception as err:  # noqa: BLE001 - an experiment: say why it failed
            rec["sampler_graph_error"] = str(err)
    rec["frame_overhead_ms"] = frame_ms - steps_per_frame * rec["step_ms"]
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="24k,1M", help="particle counts (default 24k,1M)")
    ap.add_argument("--device", default="cuda", help="Warp device (default cuda)")
    ap.add_argument("--frames", type=int, default=10, help="timed whole frames (default 10)")
    ap.add_argument("--json", help="write the records here (JSON)")
    args = ap.parse_args(argv)
    from turbsph.pipelines.bench.common import init_warp, parse_sizes

    init_warp()

    rows = []
    for size in parse_sizes(args.sizes):
        rows.append(measure(size, args.device, args.frames))
        print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in rows[-1].items()}), flush=True)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
