"""``turbsph run``: simulate a scene (or continue one) into its run folder, frame by frame.

The run writes ``RUN_DIR/checkpoint.npz`` every ``--checkpoint-every`` frames (and after its last
frame) and ``run.json`` when it starts, after every frame and at the end (:mod:`.run_folder`);
``--resume`` continues from the checkpoint (:mod:`.run_resume`). SIGINT and SIGTERM let the frame in
progress finish (:mod:`.run_signals`). Exit codes: :mod:`turbsph.pipelines.errors`.
"""

from __future__ import annotations

import csv
import signal
import sys
from pathlib import Path
from typing import Optional

from turbsph.pipelines.cli_common import one_line, version
from turbsph.pipelines.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_OUTPUT, EXIT_UNSTABLE, CliError
from turbsph.pipelines.run_arguments import default_run_folder, scene_from_arguments
from turbsph.pipelines.run_console import Progress, RunTotals, kept_frames, print_disk_estimate, print_summary, stopped_line
from turbsph.pipelines.run_folder import TIMINGS_HEADER, RunRecord, drop_frames_after, lock_run_folder, prepare_out_dir
from turbsph.pipelines.run_resume import restore, resume_point
from turbsph.pipelines.run_signals import RunStopped, StopSignals, stop_exit_code
from turbsph.pipelines.surface_command import check_surface_available, write_surfaces
from turbsph.pipelines.warp_setup import init_warp, resolve_device

def cmd_run(args) -> int:
    """``turbsph run``: simulate a scene (or continue one) into its run folder; the exit code."""
    every = args.checkpoint_every
    if every < 0:
        raise CliError(f"--checkpoint-every must be >= 0, got {every}")
    with StopSignals() as signals:
        try:
            return _run(args, signals)
        except RunStopped as stop:  # before the frame loop (building, compiling): no frame of this process written
            hint = f"; 'turbsph run --resume {args.resume}' continues it" if args.resume else ""
            print(f"turbsph: stopped by {stop} before the first frame{hint}", file=sys.stderr)
            return stop_exit_code(stop.signum)


def _run(args, signals: StopSignals) -> int:
    every = args.checkpoint_every
    if args.surface:
        check_surface_available()
    ck = None
    if args.resume is not None:
        ck, scene, scene_file, overrides = resume_point(args)
    else:
        scene, scene_file, overrides = scene_from_arguments(args)

    requested = args.device
    if ck is not None and requested is None:  # continue on the kind of device the checkpoint was written on
        kind = "cuda" if str(ck.meta.get("device", "")).startswith("cuda") else "cpu"
        requested = kind if kind == "cpu" or init_warp().is_cuda_available() else None
    device = resolve_device(requested)
    if ck is not None and not str(ck.meta.get("device", "")).startswith(device):
        print(f"turbsph: warning: the checkpoint was written on {ck.meta.get('device')}; continuing on {device}, so frames after it may differ in the last bits", file=sys.stderr)
    out = Path(args.resume) if ck is not None else Path(args.out) if args.out else default_run_folder(scene, args.conventional)
    lock = lock_run_folder(out)  # held while this function runs (the reference keeps the file open)
    if ck is None:
        prepare_out_dir(out, scene.name, args.overwrite)

    from turbsph.solver.checkpoint import CheckpointError, write_checkpoint
    from turbsph.solver.geometry import GeometryError
    from turbsph.solver.simulation import Simulation, SimulationError
    from turbsph.vtk_io import FrameWriteError, FrameWriter, write_obstacles

    try:
        graph = {"auto": None, "graph": True, "host": False}[args.step_loop]
        sim = Simulation(scene, device=device, graph=graph) if ck is None else restore(ck, scene, device, graph)
    except (GeometryError, SimulationError, CheckpointError) as err:
        raise CliError(str(err)) from None
    except MemoryError:
        raise CliError("not enough memory for this scene; use a larger particles.spacing") from None

    frames = scene.output.frames
    first = 0 if ck is None else ck.frame_index  # the frame already on disk that this process starts from
    progress = Progress(frames, args.quiet, first)
    timings_path = out / "timings.csv"
    record = RunRecord(out, scene, sim, None if ck is None else first)
    code = EXIT_OK
    writer = None
    kernel_writer = None
    append_from = None if ck is None else first + 1
    try:
        writer = FrameWriter(out, series_name=scene.name, compressor=scene.output.compressor, append_from=append_from)
        if sim.writes_kernel_series:
            kernel_writer = FrameWriter(out, series_name=f"{scene.name}_kernels", compressor=scene.output.compressor, append_from=append_from)
        if ck is not None:
            drop_frames_after(out, [scene.name] + ([f"{scene.name}_kernels"] if kernel_writer else []), first, timings_path)
        if ck is None:
            meshes = sim.obstacle_meshes()
            if meshes:
                write_obstacles(out, meshes)
            record.obstacle_files = [f"{name}.vtp" for name, _, _ in meshes]
            record.domain_walls = _write_domain_walls(out, scene, {name for name, _, _ in meshes})
        record.write("running", None, first if ck is not None else -1)
    except (FrameWriteError, OSError) as err:
        _close_quietly(writer)
        raise CliError(f"cannot write to {out}: {err}", EXIT_OUTPUT) from None
    except ValueError as err:  # a series or obstacle name that cannot be a file name
        _close_quietly(writer)
        raise CliError(f"cannot write the series of scene {scene.name!r} to {out}: {err}") from None
    if not args.quiet:
        resumed = "" if ck is None else f", resumed after frame {first} (t={ck.time:.4f} s)"
        print(
            f"turbsph {version()}: {scene.name} ({scene.solver.method}) on {sim.device}, {sim.particle_count:,} fluid + "
            f"{sim.boundary_count:,} boundary particles, {frames} frames at {scene.output.frame_rate:g}/s{' (graph)' if sim.use_graph else ''} -> {out}{resumed}",
            file=sys.stderr,
        )
    last_good = -1 if ck is None else first  # index of the last frame handed to the writer
    if ck is not None and first == frames and not args.quiet:
        print(f"turbsph: the run in {out} is complete (checkpoint after its last frame, {frames}); nothing to resume "
              f"(turbsph run --resume {out} --frames N extends it)", file=sys.stderr)
    totals = RunTotals()

    def checkpoint(index: int, force: bool = False) -> None:
        """After frame ``index``: once its files are on disk, the state that continues from it."""
        if every and (force or index % every == 0 or index == frames):
            writer.flush()
            if kernel_writer is not None:
                kernel_writer.flush()
            write_checkpoint(out, sim, scene_file=str(scene_file) if scene_file else None, overrides=overrides)
            record.checkpoint_frame = index

    try:
        with open(timings_path, "w" if ck is None else "a", newline="") as fh, signals.finishing_frames():
            table = csv.writer(fh)
            if ck is None:
                table.writerow(TIMINGS_HEADER)
                writer.write(sim.snapshot())
                last_good = 0
                checkpoint(0)
            for _ in range(frames - first):
                if signals.requested is not None:  # stop between frames, with a checkpoint after the last one
                    if record.checkpoint_frame != last_good:
                        checkpoint(last_good, force=True)
                    break
                sim.advance_frame()
                stats = sim.reset_stats()
                frame = sim.snapshot()  # copies enqueued; the writer thread waits for them and assembles the frame
                writer.write(frame)
                if kernel_writer is not None:
                    kernel_writer.write(sim.kernel_frame())
                last_good = frame.index
                table.writerow([frame.index, f"{frame.time:.9g}", stats.steps, f"{stats.wall_seconds:.6f}", frame.particle_count, stats.pressure_iterations])
                fh.flush()
                totals.add(stats.steps, stats.wall_seconds, frame.particle_count)
                if totals.frames == 1 and not args.quiet:
                    print_disk_estimate(out, [w for w in (writer, kernel_writer) if w is not None], frame.index, frames)
                progress.update(frame.index, frame.time, frame.particle_count, stats.steps, stats.wall_seconds)
                checkpoint(frame.index)
                record.write("running", None, last_good)
        writer.close()
        if kernel_writer is not None:
            kernel_writer.close()
    except SimulationError as err:
        _abandon(progress, writer, kernel_writer)
        last_good = _last_on_disk(writer, last_good)  # a frame handed over before the detector fired may itself have failed
        kept = kept_frames(last_good, out)
        print(f"turbsph: error: {one_line(err)}; {kept}", file=sys.stderr)
        code = EXIT_UNSTABLE
    except (FrameWriteError, OSError) as err:
        _abandon(progress, writer, kernel_writer)
        if isinstance(err, FrameWriteError) and isinstance(err.__cause__, SimulationError):
            # a frame's copy, assembled on the writer thread, was not finite: the frames before it are on disk
            last_good = (err.frame_index if err.frame_index is not None else last_good + 1) - 1
            kept = kept_frames(last_good, out)
            print(f"turbsph: error: {one_line(err.__cause__)}; {kept}", file=sys.stderr)
            code = EXIT_UNSTABLE
        else:
            print(f"turbsph: error: {one_line(err)}", file=sys.stderr)
            code = EXIT_OUTPUT
    except RunStopped as stop:  # a second signal, or one outside the loop: stop now, keep what is on disk
        _abandon(progress, writer, kernel_writer)
        last_good = _last_on_disk(writer, last_good)
        code = stop_exit_code(stop.signum)
        record.write("stopped", code, last_good, stopped_by=str(stop))
        print(stopped_line(str(stop), last_good, frames, out, record.checkpoint_frame), file=sys.stderr)
        return code
    except BaseException as err:  # interrupted, or a bug: keep what was written, record the run, then report
        _abandon(progress, writer, kernel_writer)
        record.write("failed", EXIT_INTERRUPTED if isinstance(err, KeyboardInterrupt) else EXIT_INTERNAL, last_good)
        raise
    if code == EXIT_OK and signals.requested is not None and last_good < frames:
        name = signal.Signals(signals.requested).name
        code = stop_exit_code(signals.requested)
        record.write("stopped", code, last_good, stopped_by=name)
        print(stopped_line(name, last_good, frames, out, record.checkpoint_frame), file=sys.stderr)
        return code
    record.write({EXIT_OK: "done", EXIT_UNSTABLE: "unstable"}.get(code, "failed"), code, last_good)
    if code == EXIT_OK:
        progress.end_line()
        preview = _write_preview(out, scene, last_good) if args.preview else None
        if args.surface:
            surface = write_surfaces(out, scene.name, scene.particles.spacing, scene.fluid.rest_density,
                                     scene.output.compressor, args.quiet)
            if not args.quiet:
                print(f"turbsph: surface series {surface}", file=sys.stderr)
            record.surface_series = surface.name
            record.write("done", code, last_good)
        if not args.quiet:
            print_summary(out, scene, progress, totals, last_good, first, preview, sim.health.wall_net_total)
    return code


def _write_domain_walls(out: Path, scene, obstacle_names: set) -> Optional[str]:
    """Write the box's wall faces once as ``<name>_domain.vtp`` (open faces and periodic axes left out); the file name."""
    from turbsph.vtk_io import domain_walls_file_stem, domain_walls_mesh, wall_faces, write_obstacles

    domain = scene.domain
    if not domain.walls:
        return None
    lower, upper = domain.open_mask()
    open_faces = [f"{axis}-" for axis, is_open in zip("xyz", lower) if is_open] + [f"{axis}+" for axis, is_open in zip("xyz", upper) if is_open]
    faces = wall_faces(open_faces, domain.periodic)
    stem = domain_walls_file_stem(scene.name)
    if not faces or stem in obstacle_names:
        return None
    points, triangles = domain_walls_mesh(domain.lo, domain.hi, faces)
    write_obstacles(out, [(stem, points, triangles)], compressor=scene.output.compressor)
    return f"{stem}.vtp"


def _write_preview(out: Path, scene, index: int) -> Optional[Path]:
    """``--preview``: ``preview.png`` of frame ``index`` (headless); a warning, not a failure, if it cannot be made."""
    from turbsph.pipelines.figures import preview_image
    from turbsph.vtk_io.series import frame_file_name

    target = out / "preview.png"
    try:
        preview_image(out / frame_file_name(scene.name, index), target, domain=(scene.domain.lo, scene.domain.hi), spacing=scene.particles.spacing)
    except Exception as err:  # rendering is optional: the run's frames are all on disk already
        print(f"turbsph: warning: no preview written ({type(err).__name__}: {one_line(err)})", file=sys.stderr)
        return None
    return target


def _close_quietly(writer) -> None:
    if writer is None:
        return
    try:
        writer.close()
    except Exception:  # the first error has been reported already
        pass


def _abandon(progress: Progress, *writers) -> None:
    """After a failure or a stop: close the writers (their errors are reported already) and end the progress line."""
    for writer in writers:
        _close_quietly(writer)
    progress.end_line()


def _last_on_disk(writer, last_good: int) -> int:
    """``last_good``, or the frame before the one the writer failed on where that is earlier."""
    failed = writer.error if writer is not None else None
    if failed is not None and failed.frame_index is not None:
        return min(last_good, failed.frame_index - 1)
    return last_good
