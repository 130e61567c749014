"""Speed: steps/s and particle-steps/s on a device, after warm-up, synchronised.

    turbsph bench speed [--sizes 24k,250k,1M,4M | --spacings 0.04,0.03,0.02] [--scene SCENE]
        [--variants conventional,method] [--device cuda] [--loops graph,host] [--profile]
        [--json FILE] [--markdown FILE]                                       # the size sweep (default: the dam break)
    turbsph bench frames SCENE [--variants scene|conventional,method] [--frames 5] [--warmup 1]
        [--set k=v ...] [--json FILE] [--label NAME]                          # whole frames (Table 1's definition)

The sweep scales the scene's particle spacing to each target count, times
fixed batches of steps (after warm-up steps, synchronised) until at least
``--min-seconds`` of wall time have passed, then, with ``--profile``, times
each pass separately (a device synchronisation after every pass, so the
breakdown's sum is larger than the unprofiled step) and the frame snapshot
(device-to-host copy of the output arrays, the only output work on the
stepping thread; the VTK write runs on a background thread). Memory per
particle is the Warp memory pool's high-water mark over the particle capacity
on CUDA, and the allocation estimate on the CPU. Compilation is excluded.

``--spacings`` runs the scene at the given particle spacings instead of scaling it to ``--sizes``
(``--scene sample_scenes/spheric_test2.toml --spacings 0.04,0.03,0.02``: the SPHERIC rows).

Every row also gives the neighbourhoods the timed steps walked: the mean length of the fluid-fluid lists
(the particle itself included, as the density sum includes it) and of the fluid-boundary lists, read from
the last timed step's lists; ``pair_interactions_per_second`` = (fluid + boundary neighbours per particle)
x particle-steps/s, the pairs of ONE walk over both lists per step. A step walks them several times (the
density, the forces, two walks per PCISPH iteration, the vorticity passes), so this is a rate per walk, not
the total pair evaluations. ``wall_seconds_per_simulated_second`` = wall seconds / simulated seconds of the
timed steps (their mean dt: ``mean_dt``); the steps run free (no frame-time clamp), from the lattice start
unless ``--settle-frames``.

``frames`` runs whole frames (cell sorting and instant-kernel regeneration
included, no output written): seconds per frame = stepping wall time / frames,
the paper's Table 1 definition. With ``--variants conventional,method`` it runs
both and prints the Table 1 row beside the paper's.

Neither imports VTK, so they run where only Warp and numpy are installed.
"""

from __future__ import annotations

import argparse
import time

from turbsph.solver.scene import CONVENTIONAL_OVERRIDES as CONVENTIONAL

from .common import (
    append_jsonl,
    bad_input,
    check_scene,
    exit_status,
    hardware,
    log,
    markdown_table,
    parse_choices,
    parse_floats,
    parse_sizes,
    resolve_device,
    scene_argument,
    source_version,
    spacing_for_count,
    write_json,
    write_text,
)

DEFAULT_SWEEP_SCENE = "sample_scenes/dam_break.toml"
LOOPS = {"auto": None, "graph": True, "host": False}


# ------------------------------------------------------------------ the sweep


def time_steps(sim, *, warmup_steps: int, batch: int, min_seconds: float, simulated: list | None = None) -> tuple[int, float]:
    """Run ``warmup_steps``, then batches of ``batch`` steps until ``min_seconds``; (steps, seconds), synchronised.

    ``simulated``: when given, the simulated seconds of the timed steps are appended to it (two host reads
    outside the timed span).
    """
    import warp as wp

    sim.run_steps(warmup_steps)
    sim.run_steps(warmup_steps)  # the graph path captures on its second call
    wp.synchronize_device(sim.device)
    sim.reset_stats()
    t_start = sim.time if simulated is not None else 0.0
    steps, t0 = 0, time.perf_counter()
    while True:
        sim.run_steps(batch)
        steps += batch
        wp.synchronize_device(sim.device)
        seconds = time.perf_counter() - t0
        if seconds >= min_seconds:
            if simulated is not None:
                simulated.append(sim.time - t_start)
            return steps, seconds


def neighbor_counts(sim) -> dict:
    """Mean neighbours per fluid particle in the current lists: fluid-fluid (self included) and fluid-boundary.

    From :meth:`Simulation.neighbor_counts` (one host copy of each list's counts).
    """
    if sim.particle_count == 0:
        return {"neighbors_fluid_per_particle": 0.0, "neighbors_boundary_per_particle": 0.0}
    fluid, boundary = sim.neighbor_counts()
    return {"neighbors_fluid_per_particle": float(fluid.mean()), "neighbors_boundary_per_particle": float(boundary.mean())}


def measure_size(scene_path, *, target: int | None, variant: str, device: str, warmup_steps: int, batch: int,
                 min_seconds: float, profile: bool, overrides=(), graph=None, settle_frames: int = 0,
                 neighbor_layout: str | None = None, block_dim: int = 256, spacing: float | None = None) -> dict:
    """One row of the sweep: the scene at ``target`` particles (or at ``spacing``), conventional or the full method.

    ``settle_frames``: whole frames run first (cell sorting, kernel regeneration included), so that the
    timed steps start from a flow that has mixed instead of the lattice start.
    """
    import warp as wp

    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    if spacing is None:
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
    sim.begin_free_run()  # no frame-time clamp; instant kernels exist (else the large scale has nothing to do and looks free)
    simulated: list[float] = []
    steps, seconds = time_steps(sim, warmup_steps=warmup_steps, batch=batch, min_seconds=min_seconds, simulated=simulated)
    stats = sim.reset_stats()
    neighbours = neighbor_counts(sim)  # the lists of the last timed step
    n = sim.particle_count
    capacity = sim.capacity
    if pooled:
        high = wp.get_mempool_used_mem_high(dev) - before
        bytes_per_particle, memory_source = high / capacity, "measured (Warp mempool high-water mark)"
    else:
        bytes_per_particle, memory_source = sim.estimated_device_bytes() / capacity, "estimated (allocation model)"
    row = {
        "scene": scene.name, "variant": variant, "method": scene.solver.method, "target": target, "spacing": spacing,
        "fluid_particles": n, "boundary_particles": sim.boundary_count, "device": str(sim.device),
        "device_name": getattr(sim.device, "name", str(sim.device)), "steps": steps, "wall_seconds": seconds,
        "ms_per_step": 1e3 * seconds / steps, "steps_per_second": steps / seconds,
        "particle_steps_per_second": steps * n / seconds,
        "pressure_iterations_per_step": stats.pressure_iterations / max(stats.steps, 1),
        "bytes_per_particle": bytes_per_particle, "memory_source": memory_source, "setup_seconds": setup_s,
        "graph": sim.use_graph,
        "settle_frames": settle_frames,
        "sort_every": scene.solver.sort_every,
        "neighbor_layout": sim.neighbor_layout,
        "block_dim": sim.block_dim,
        "simulated_seconds": sim.time,
        **neighbours,
        "pair_interactions_per_second": (neighbours["neighbors_fluid_per_particle"] + neighbours["neighbors_boundary_per_particle"]) * steps * n / seconds,
        "support_radius": sim.model.support,
        "timed_simulated_seconds": simulated[0],
        "mean_dt": simulated[0] / steps,
        "wall_seconds_per_simulated_second": seconds / simulated[0] if simulated[0] > 0 else None,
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

    ``frame_sync_ms``: :meth:`Simulation.frame` (copy and assemble, all on the stepping thread);
    ``snapshot_call_ms``: :meth:`Simulation.snapshot` returning (what the run loop pays);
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
    body = []
    for r in rows:
        if "error" in r:
            size = f"{r['target']:,} (target)" if r.get("target") else f"d = {r.get('spacing')} m"
            body.append([r["variant"], r.get("loop", ""), "", "", size, "", f"failed: {r['error'][:120]}"] + [""] * 9)
            continue
        snap = f"{r['frame_sync_ms']:.1f} / {r['snapshot_call_ms']:.2f} / {r['snapshot_stall_ms']:.1f}" if "snapshot_call_ms" in r else ""
        wps = r.get("wall_seconds_per_simulated_second")
        body.append([r["variant"], "graph" if r.get("graph") else "host", r["method"], r["device_name"], f"{r['fluid_particles']:,}",
                     f"{1e3 * r['spacing']:.4g}", f"{r['ms_per_step']:.3f}", f"{r['steps_per_second']:,.1f}", f"{r['particle_steps_per_second']:.3e}",
                     f"{r['neighbors_fluid_per_particle']:.1f} / {r['neighbors_boundary_per_particle']:.1f}",
                     f"{r['pair_interactions_per_second']:.3e}", f"{1e3 * r['mean_dt']:.3f}", f"{wps:,.1f}" if wps else "-",
                     f"{r['pressure_iterations_per_step']:.2f}", f"{r['bytes_per_particle']:,.0f}", snap])
    table = markdown_table(
        ["variant", "loop", "solver", "device", "particles", "d [mm]", "ms/step", "steps/s", "particle-steps/s",
         "neighbours/particle fluid / boundary", "pairs/s (one walk per step)", "mean dt [ms]", "wall s / simulated s",
         "PCISPH iter/step", "bytes/particle", "frame ms: sync / async call / stall"], body, "llllrrrrrrrrrrrr")
    profiled = [r for r in rows if r.get("pass_ms_per_step")]  # failed rows have none
    if not profiled:
        return table
    names = sorted({k for r in profiled for k in r["pass_ms_per_step"]}, key=lambda k: -max(r["pass_ms_per_step"].get(k, 0) for r in profiled))
    passes = markdown_table(
        ["pass"] + [f"{r['variant']} {r['fluid_particles'] / 1e6:.3g}M" for r in profiled],
        [[k] + [f"{r['pass_ms_per_step'].get(k, 0.0):.3f}" for r in profiled] for k in names], "l" + "r" * len(profiled))
    return f"{table}\n\nPer pass (ms/step, each pass synchronised):\n\n{passes}"


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--scene", default=DEFAULT_SWEEP_SCENE, help=f"scene to scale (default {DEFAULT_SWEEP_SCENE}, installed with turbsph)")
    ap.add_argument("--sizes", default="24k,250k,1M,4M", help="target fluid particle counts (default 24k,250k,1M,4M)")
    ap.add_argument("--spacings", default="", help="particle spacings [m] to run instead of --sizes, e.g. 0.04,0.03,0.02")
    ap.add_argument("--variants", default="conventional,method", help="conventional (turbulence off) and/or method (the scene's turbulence)")
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    ap.add_argument("--loops", default="auto", help="auto (the device's default), graph (captured step graphs), host (host loop), or a list: graph,host")
    ap.add_argument("--warmup-steps", type=int, default=20, help="steps run (twice) before timing: module loads, graph capture (default 20)")
    ap.add_argument("--batch", type=int, default=20, help="steps per timed batch (default 20)")
    ap.add_argument("--min-seconds", type=float, default=2.0, help="time batches until this much wall time (default 2)")
    ap.add_argument("--profile", action="store_true", help="also time each pass and the frame snapshot (host-loop rows only)")
    ap.add_argument("--settle-frames", type=int, default=0, help="whole frames to run before timing, so the flow has mixed (default 0: the lattice start)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="extra scene override, e.g. solver.method=wcsph")
    ap.add_argument("--neighbor-layout", choices=("auto", "particle-major", "slot-major"), default="auto",
                    help="memory layout of the neighbour lists (default auto: slot-major on CUDA, particle-major on the CPU)")
    ap.add_argument("--block-dim", type=int, default=256, help="CUDA threads per block of a step's per-particle kernels (default 256)")
    ap.add_argument("--json", help="write the rows and the hardware here (JSON; rewritten after every row)")
    ap.add_argument("--markdown", help="write the table here (Markdown)")


def run_sweep(args) -> int:
    """``turbsph bench speed``: the size sweep; exit 3 when a size failed."""
    from turbsph.solver.scene import SceneError
    from turbsph.solver.simulation import SimulationError, check_block_dim

    device = resolve_device(args.device)
    scene = scene_argument(args.scene)
    check_scene(scene, args.overrides)
    spacings = parse_floats("--spacings", args.spacings)
    if any(not (d > 0) for d in spacings):
        raise bad_input(f"--spacings {args.spacings!r}: every spacing must be > 0")
    # (target, spacing) per size: a target count scaled to, or a spacing as given
    sizes = [(None, d) for d in spacings] if spacings else [(t, None) for t in parse_sizes(args.sizes)]
    variants = parse_choices("--variants", args.variants, ("conventional", "method"))
    loops = parse_choices("--loops", args.loops, tuple(LOOPS))
    if args.settle_frames < 0:
        raise bad_input(f"--settle-frames {args.settle_frames}: must be >= 0")
    if args.warmup_steps < 0 or args.batch < 1:
        raise bad_input("--warmup-steps must be >= 0 and --batch >= 1")
    try:
        check_block_dim(args.block_dim)
    except ValueError as err:
        raise bad_input(f"--block-dim {args.block_dim}: {err}") from None
    result = {"benchmark": "speed", "hardware": hardware(device), "source": source_version(), "date": time.strftime("%Y-%m-%d"),
              "scene": str(args.scene), "rows": []}
    rows = result["rows"]
    for target, spacing in sizes:
        for variant, loop in [(v, lp) for v in variants for lp in loops]:
            try:
                r = measure_size(scene, target=target, variant=variant, device=device, warmup_steps=args.warmup_steps, batch=args.batch,
                                 min_seconds=args.min_seconds, profile=args.profile and loop != "graph", overrides=args.overrides,
                                 graph=LOOPS[loop], settle_frames=args.settle_frames,
                                 neighbor_layout=None if args.neighbor_layout == "auto" else args.neighbor_layout,
                                 block_dim=args.block_dim, spacing=spacing)
            except (SimulationError, MemoryError, SceneError) as err:  # one size failing keeps the sweep going, and says why
                size = f"{target:>10,} particles" if target else f"d = {spacing} m"
                log(f"{variant:12s} {size}  failed: {err}")
                rows.append({"variant": variant, "loop": loop, "target": target, "spacing": spacing, "error": " ".join(str(err).split())})
                continue
            rows.append(r)
            log(f"{variant:12s} {'graph' if r['graph'] else 'host':5s} {r['fluid_particles']:>10,} particles  {r['ms_per_step']:9.3f} ms/step  "
                f"{r['particle_steps_per_second']:.3e} particle-steps/s  {r['neighbors_fluid_per_particle']:.1f}+{r['neighbors_boundary_per_particle']:.1f} "
                f"neighbours  {r['bytes_per_particle']:,.0f} B/particle")
            if args.json:  # after every row: a later size that runs out of time or memory keeps the earlier ones
                write_json(args.json, result)
    if args.json:
        write_json(args.json, result)
    table = sweep_markdown(rows)
    print(table)
    if args.markdown:
        write_text(args.markdown, table)
    return exit_status(sum("error" in r for r in rows))


# ------------------------------------------------------------------ whole frames


def run_frames(scene_path, *, device: str, frames: int, warmup: int, overrides=(), profile: bool = False) -> dict:
    """Whole frames of one scene, no output: seconds per frame (Table 1's definition), steps/s, per-pass times."""
    import warp as wp

    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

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
    return {
        "scene": scene.name,
        "method": scene.solver.method,
        "overrides": list(overrides),
        "device": str(sim.device),
        "device_name": getattr(sim.device, "name", str(sim.device)),
        "fluid_particles": n,
        "emitted_particles": sim.sources.emitted if sim.sources.active else None,
        "removed_particles": sim.sources.removed if sim.sources.active else None,
        "boundary_particles": sim.boundary_count,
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
    }


def add_frames_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("scene", help="scene file, e.g. sample_scenes/dam_break.toml")
    ap.add_argument("--variants", default="scene", help="scene (as the file says; default) or conventional,method (the Table 1 pair)")
    ap.add_argument("--device", default=None, help="cpu or cuda (default: cuda when present)")
    ap.add_argument("--frames", type=int, default=5, help="timed frames (default 5)")
    ap.add_argument("--warmup", type=int, default=1, help="frames run before timing: module loads, graph capture (default 1)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="scene override, e.g. particles.spacing=0.00928")
    ap.add_argument("--profile", action="store_true", help="time each pass (a synchronisation after every pass: slower steps)")
    ap.add_argument("--json", help="append one JSON line per run (with the hardware) to this file")
    ap.add_argument("--label", default="", help="name of the run(s) in the table and the JSON")


def frames_markdown(rows) -> str:
    """The whole-frame runs as a table."""
    body = [[r.get("label") or r["scene"], r.get("variant", ""), r["method"], r["device_name"], f"{r['fluid_particles']:,}", f"{r['steps']:,}",
             f"{r['seconds_per_frame']:.4f}", f"{r['steps_per_second']:.1f}", f"{r['particle_steps_per_second']:.3e}",
             f"{r['pressure_iterations_per_step']:.2f}"] for r in rows]
    return markdown_table(["run", "variant", "solver", "device", "particles", "steps", "s/frame", "steps/s", "particle-steps/s", "PCISPH iter/step"],
                          body, "llllrrrrrr")


def run_frames_command(args) -> int:
    """``turbsph bench frames``: whole frames of one scene (or its Table 1 pair)."""
    from turbsph.solver.scene import SceneError
    from turbsph.solver.simulation import SimulationError

    device = resolve_device(args.device)
    scene = scene_argument(args.scene)
    check_scene(scene, args.overrides)
    variants = ["scene"] if args.variants == "scene" else parse_choices("--variants", args.variants, ("conventional", "method"))
    if args.frames < 1 or args.warmup < 0:
        raise bad_input("--frames must be >= 1 and --warmup >= 0")
    hw, source = hardware(device), source_version()
    rows, failed = [], 0
    for variant in variants:
        overrides = [*args.overrides, *(CONVENTIONAL if variant == "conventional" else ())]
        try:
            r = run_frames(scene, device=device, frames=args.frames, warmup=args.warmup, overrides=overrides, profile=args.profile)
        except (SimulationError, MemoryError, SceneError) as err:
            failed += 1
            log(f"{args.label or args.scene} {variant}: failed: {' '.join(str(err).split())}")
            continue
        r.update(label=args.label, variant=variant, hardware=hw, source=source, date=time.strftime("%Y-%m-%d"))
        rows.append(r)
        if args.json:
            append_jsonl(args.json, r)
    if rows:
        print(frames_markdown(rows))
    for r in rows:
        if r["pass_seconds"]:
            total = sum(r["pass_seconds"].values())
            print(f"\nper pass, {r.get('label') or r['scene']} {r['variant']}:")
            for name, s in sorted(r["pass_seconds"].items(), key=lambda kv: -kv[1]):
                print(f"    {name:48s} {s / max(r['steps'], 1) * 1e3:9.3f} ms/step  {100 * s / total:5.1f} %")
    pair = {r["variant"]: r for r in rows}
    if {"conventional", "method"} <= set(pair):
        from turbsph.pipelines.table1 import table1_markdown, table1_row

        def summary(r: dict) -> dict:
            return {"scene": r["scene"], "device": r["device_name"], "particles": r["fluid_particles"], "frames": r["frames"],
                    "seconds_per_frame": r["seconds_per_frame"]}

        print("\n" + table1_markdown([table1_row(summary(pair["conventional"]), summary(pair["method"]))]))
    return exit_status(failed)

