"""Speed benchmark: steps/s and particle-steps/s of a scene on a device, after warm-up, synchronised.

    turbsph bench speed [--sizes 24k,250k,1M,4M] [--variants conventional,method] [--device cuda]
        [--profile] [--json FILE] [--markdown FILE]           # the dam-break size sweep (issue 6/7)
    python -m pipelines.bench_speed SCENE [--device cuda] [--frames 5] [--warmup 1] [--set k=v ...]
        [--profile] [--json FILE] [--label NAME]               # one scene, whole frames (Table 1 style)

The sweep scales the scene's particle spacing to each target count, times
fixed batches of steps (after warm-up steps, synchronised) until at least
``--min-seconds`` of wall time have passed, then, with ``--profile``, times
each pass separately (a device synchronisation after every pass, so the
breakdown's sum is larger than the unprofiled step) and the frame snapshot
(device-to-host copy of the output arrays, the only output work on the
stepping thread; the VTK write runs on a background thread). Memory per
particle is the Warp memory pool's high-water mark over the particle capacity
on CUDA, and the allocation estimate on the CPU. Compilation is excluded.
Imports no VTK, so it runs where only Warp and numpy are installed.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time

from solver.scene import CONVENTIONAL_OVERRIDES as CONVENTIONAL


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


DEFAULT_SWEEP_SCENE = "sample_scenes/dam_break.toml"


def parse_count(text: str) -> int:
    """'24k' -> 24000, '1M' -> 1000000, '250000' -> 250000."""
    t = text.strip().lower().replace("_", "")
    scale = {"k": 1_000, "m": 1_000_000}.get(t[-1:], 1)
    try:
        value = float(t[:-1] if scale > 1 else t) * scale
    except ValueError:
        raise ValueError(f"--sizes: {text!r} is not a particle count (e.g. 24k, 1M)") from None
    if value < 1:
        raise ValueError(f"--sizes: {text!r} must be at least 1 particle")
    return int(round(value))


def parse_sizes(text: str) -> list[int]:
    """A ``--sizes`` list: '24k,250k,1M' -> [24000, 250000, 1000000] (ValueError names a bad entry)."""
    return [parse_count(t) for t in text.split(",") if t.strip()]


def fluid_lattice_count(scene) -> int:
    """Particles the scene's fluid blocks hold on its lattice (before overlap removal)."""
    from solver.geometry import box_lattice_shape

    return sum(math.prod(box_lattice_shape(b.lo, b.hi, scene.particles.spacing)) for b in scene.fluid_blocks)


def spacing_for_count(scene_path: str, target: int, overrides=()) -> tuple[float, int]:
    """The particle spacing whose fluid lattice is closest to ``target`` particles, and that count."""
    from solver.scene import load_scene

    base = load_scene(scene_path, list(overrides))
    n0 = fluid_lattice_count(base)
    if n0 == 0:
        raise ValueError(f"{scene_path}: no fluid blocks to scale")
    spacing = base.particles.spacing * (n0 / target) ** (1.0 / 3.0)
    best = None
    for trial in (spacing * f for f in (0.995, 1.0, 1.005)):
        n = fluid_lattice_count(load_scene(scene_path, [*overrides, f"particles.spacing={trial:.8g}"]))
        if best is None or abs(n - target) < abs(best[1] - target):
            best = (float(f"{trial:.8g}"), n)
    return best


def time_steps(sim, *, warmup_steps: int, batch: int, min_seconds: float) -> tuple[int, float]:
    """Run ``warmup_steps``, then batches of ``batch`` steps until ``min_seconds``; (steps, seconds), synchronised."""
    import warp as wp

    sim.run_steps(warmup_steps)
    sim.run_steps(warmup_steps)  # the graph path captures on its second call
    wp.synchronize_device(sim.device)
    sim.reset_stats()
    steps, t0 = 0, time.perf_counter()
    while True:
        sim.run_steps(batch)
        steps += batch
        wp.synchronize_device(sim.device)
        seconds = time.perf_counter() - t0
        if seconds >= min_seconds:
            return steps, seconds


def measure_size(scene_path: str, *, target: int, variant: str, device: str, warmup_steps: int, batch: int,
                 min_seconds: float, profile: bool, overrides=(), graph=None, settle_frames: int = 0,
                 neighbor_layout: str | None = None, block_dim: int = 256) -> dict:
    """One row of the sweep: the scene at ``target`` particles, conventional or the full method.

    ``settle_frames``: whole frames run first (cell sorting, kernel regeneration included), so that the
    timed steps start from a flow that has mixed instead of the lattice start.
    """
    import numpy as np
    import warp as wp

    from solver.scene import load_scene
    from solver.simulation import Simulation, estimated_bytes

    spacing, _ = spacing_for_count(scene_path, target, overrides)
    extra = [*overrides, f"particles.spacing={spacing}", *(CONVENTIONAL if variant == "conventional" else ())]
    scene = load_scene(scene_path, extra)
    dev = wp.get_device(device)
    pooled = dev.is_cuda and wp.is_mempool_enabled(dev)
    before = wp.get_mempool_used_mem_current(dev) if pooled else 0
    t0 = time.perf_counter()
    sim = Simulation(scene, device=device, graph=graph, neighbor_layout=neighbor_layout, block_dim=block_dim)
    setup_s = time.perf_counter() - t0
    for _ in range(settle_frames):
        sim.advance_frame()
    sim.state.frame_end.assign(np.array([1.0e30], dtype=np.float64))  # free-running steps: no frame-time clamp
    sim.turbulence.start_frame(sim.frame_index)  # instant kernels exist (else the large scale has nothing to do and looks free)
    steps, seconds = time_steps(sim, warmup_steps=warmup_steps, batch=batch, min_seconds=min_seconds)
    stats = sim.reset_stats()
    n = sim.particle_count
    capacity = sim.state.capacity
    if pooled:
        high = wp.get_mempool_used_mem_high(dev) - before
        bytes_per_particle, memory_source = high / capacity, "measured (Warp mempool high-water mark)"
    else:
        bytes_per_particle = estimated_bytes(capacity, len(sim.boundary_x), scene) / capacity
        memory_source = "estimated (allocation model)"
    row = {
        "scene": scene.name, "variant": variant, "method": scene.solver.method, "target": target, "spacing": spacing,
        "fluid_particles": n, "boundary_particles": int(len(sim.boundary_x)), "device": str(sim.device),
        "device_name": getattr(sim.device, "name", str(sim.device)), "steps": steps, "wall_seconds": seconds,
        "ms_per_step": 1e3 * seconds / steps, "steps_per_second": steps / seconds,
        "particle_steps_per_second": steps * n / seconds,
        "pressure_iterations_per_step": stats.pressure_iterations / max(stats.steps, 1),
        "bytes_per_particle": bytes_per_particle, "memory_source": memory_source, "setup_seconds": setup_s,
        "graph": sim.use_graph,
        "settle_frames": settle_frames,
        "sort_every": scene.solver.sort_every,
        "neighbor_layout": sim.fluid_nb.layout,
        "block_dim": sim.block_dim,
        "simulated_seconds": sim.time,
    }
    if profile:
        sim.profile = True
        sim.reset_stats()
        profiled_steps = max(5, min(steps, 50))
        for _ in range(profiled_steps):
            sim.step()
        wp.synchronize_device(sim.device)
        stats = sim.reset_stats()
        row["pass_ms_per_step"] = {k: 1e3 * v / profiled_steps for k, v in stats.pass_seconds.items()}
        sim.profile = False
        row.update(snapshot_costs(sim))
    del sim
    return row


def snapshot_costs(sim, repeats: int = 3) -> dict:
    """What writing a frame costs the stepping thread and the device (synchronised timings, median of ``repeats``).

    ``frame_sync_ms``: :meth:`Simulation.frame` (copy and assemble, all on the stepping thread: the old way);
    ``snapshot_call_ms``: :meth:`Simulation.snapshot` returning (what the run loop pays now);
    ``snapshot_stall_ms``: on CUDA, the stream time of the copies (timing events recorded around them
    inside the snapshot), which the next steps wait behind; on the CPU, the call itself (the copies are
    synchronous); ``snapshot_assembly_ms``: ``result()``, which the writer thread does while the solver steps.
    """
    import numpy as np
    import warp as wp

    dev = sim.device
    ms = lambda v: 1e3 * float(np.median(v))  # noqa: E731
    sync, call, stall, assembly = [], [], [], []
    for _ in range(repeats):
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        sim.frame()
        sync.append(time.perf_counter() - t0)
    for _ in range(repeats):
        wp.synchronize_device(dev)
        timing = (wp.Event(dev, enable_timing=True), wp.Event(dev, enable_timing=True)) if dev.is_cuda else None
        t0 = time.perf_counter()
        pending = sim.snapshot(timing=timing)
        call.append(time.perf_counter() - t0)
        stall.append(1e-3 * wp.get_event_elapsed_time(*timing) if timing else call[-1])
        t1 = time.perf_counter()
        pending.result()
        assembly.append(time.perf_counter() - t1)
    return {"frame_sync_ms": ms(sync), "snapshot_call_ms": ms(call), "snapshot_stall_ms": ms(stall), "snapshot_assembly_ms": ms(assembly)}


def sweep_markdown(rows) -> str:
    """The sweep as a Markdown table (and a per-pass table when profiled)."""
    lines = [
        "| variant | loop | solver | device | particles | ms/step | steps/s | particle-steps/s | PCISPH iter/step | bytes/particle | frame ms: sync / async call / stall |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['variant']} | | | | {r['target']:,} (target) | failed: {r['error'][:120]} | | | | | |")
            continue
        snap = f"{r['frame_sync_ms']:.1f} / {r['snapshot_call_ms']:.2f} / {r['snapshot_stall_ms']:.1f}" if "snapshot_call_ms" in r else ""
        lines.append(
            f"| {r['variant']} | {'graph' if r.get('graph') else 'host'} | {r['method']} | {r['device_name']} | {r['fluid_particles']:,} | {r['ms_per_step']:.3f} | "
            f"{r['steps_per_second']:,.1f} | {r['particle_steps_per_second']:.3e} | {r['pressure_iterations_per_step']:.2f} | "
            f"{r['bytes_per_particle']:,.0f} | {snap} |"
        )
    profiled = [r for r in rows if r.get("pass_ms_per_step")]  # failed rows have none
    if profiled:
        names = sorted({k for r in profiled for k in r["pass_ms_per_step"]}, key=lambda k: -max(r["pass_ms_per_step"].get(k, 0) for r in profiled))
        lines += ["", "Per pass (ms/step, each pass synchronised):", "",
                  "| pass | " + " | ".join(f"{r['variant']} {r['fluid_particles'] / 1e6:.3g}M" for r in profiled) + " |",
                  "|---|" + "---:|" * len(profiled)]
        for k in names:
            lines.append(f"| {k} | " + " | ".join(f"{r['pass_ms_per_step'].get(k, 0.0):.3f}" for r in profiled) + " |")
    return "\n".join(lines)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--scene", default=DEFAULT_SWEEP_SCENE, help=f"scene to scale (default {DEFAULT_SWEEP_SCENE})")
    ap.add_argument("--sizes", default="24k,250k,1M,4M", help="target fluid particle counts (default 24k,250k,1M,4M)")
    ap.add_argument("--variants", default="conventional,method", help="conventional (turbulence off) and/or method (the scene's turbulence)")
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    ap.add_argument("--loops", default="auto", help="auto (the device's default), graph (captured frame/step graphs), host (host loop), or a list: graph,host")
    ap.add_argument("--warmup-steps", type=int, default=20)
    ap.add_argument("--batch", type=int, default=20, help="steps per timed batch (default 20)")
    ap.add_argument("--min-seconds", type=float, default=2.0, help="time batches until this much wall time (default 2)")
    ap.add_argument("--profile", action="store_true", help="also time each pass and the frame snapshot")
    ap.add_argument("--settle-frames", type=int, default=0, help="whole frames to run before timing, so the flow has mixed (default 0: the lattice start)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="extra scene override, e.g. solver.method=wcsph")
    ap.add_argument("--neighbor-layout", choices=("auto", "particle-major", "slot-major"), default="auto",
                    help="memory layout of the neighbour lists (default auto: slot-major on CUDA, particle-major on the CPU)")
    ap.add_argument("--block-dim", type=int, default=256, help="CUDA threads per block of a step's per-particle kernels (default 256)")
    ap.add_argument("--json", help="write the rows here (JSON)")
    ap.add_argument("--markdown", help="write the table here (Markdown)")


def run_sweep(args) -> int:
    import warp as wp

    wp.config.quiet = True
    from solver.scene import SceneError
    from solver.simulation import SimulationError, check_block_dim, default_device

    device = args.device or default_device()
    try:
        sizes = parse_sizes(args.sizes)
    except ValueError as err:
        print(f"turbsph: error: {err}", file=sys.stderr)
        return 2
    variants = [v for v in args.variants.split(",") if v]
    for v in variants:
        if v not in ("conventional", "method"):
            print(f"turbsph: error: --variants {v!r}: use conventional and/or method", file=sys.stderr)
            return 2
    loops = [v for v in args.loops.split(",") if v]
    for v in loops:
        if v not in ("auto", "graph", "host"):
            print(f"turbsph: error: --loops {v!r}: use auto, graph and/or host", file=sys.stderr)
            return 2
    if args.settle_frames < 0:
        print(f"turbsph: error: --settle-frames {args.settle_frames}: must be >= 0", file=sys.stderr)
        return 2
    try:
        check_block_dim(args.block_dim)
    except ValueError as err:
        print(f"turbsph: error: --block-dim {args.block_dim}: {err}", file=sys.stderr)
        return 2
    rows = []
    for target in sizes:
        for variant, loop in [(v, lp) for v in variants for lp in loops]:
            graph = {"auto": None, "graph": True, "host": False}[loop]
            try:
                r = measure_size(args.scene, target=target, variant=variant, device=device, warmup_steps=args.warmup_steps, batch=args.batch,
                                 min_seconds=args.min_seconds, profile=args.profile and loop != "graph", overrides=args.overrides, graph=graph,
                                 settle_frames=args.settle_frames,
                                 neighbor_layout=None if args.neighbor_layout == "auto" else args.neighbor_layout,
                                 block_dim=args.block_dim)
            except (SimulationError, MemoryError, SceneError) as err:  # one size failing keeps the sweep going, and says why
                print(f"{variant:12s} {target:>10,} particles  failed: {err}", file=sys.stderr, flush=True)
                rows.append({"variant": variant, "target": target, "error": str(err)})
                continue
            r.update(host=platform.node(), python=platform.python_version(), warp=wp.config.version, date=time.strftime("%Y-%m-%d"))
            rows.append(r)
            print(f"{variant:12s} {'graph' if r['graph'] else 'host':5s} {r['fluid_particles']:>10,} particles  {r['ms_per_step']:9.3f} ms/step  "
                  f"{r['particle_steps_per_second']:.3e} particle-steps/s  {r['bytes_per_particle']:,.0f} B/particle", file=sys.stderr, flush=True)
            if args.json:  # after every row: a later size that runs out of time or memory keeps the earlier ones
                with open(args.json, "w") as fh:
                    json.dump(rows, fh, indent=1)
    table = sweep_markdown(rows)
    print(table)
    if args.markdown:
        with open(args.markdown, "w") as fh:
            fh.write(table + "\n")
    return 0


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
