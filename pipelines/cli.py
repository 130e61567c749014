"""The ``turbsph`` command line.

    turbsph run SCENE [--out DIR] [--device cpu|cuda] [--frames N] [--set key.path=value ...] [--conventional]
                      [--overwrite] [--preview] [--quiet] [--checkpoint-every N] [--step-loop auto|graph|host]
    turbsph run --resume RUN_DIR [--frames N] [--device cpu|cuda] [--quiet] [--checkpoint-every N]
    turbsph figure ... | analyze ... | bench ...   (turbsph.pipelines.figure_cli, pipelines.bench)
    turbsph --version

The subcommands are one table, :data:`COMMANDS` (name -> register, run). A run
writes ``RUN_DIR/checkpoint.npz`` every ``--checkpoint-every`` frames (and after
its last frame); ``--resume`` continues a stopped or killed run from it with the
scene stored there and rewrites the frames after it (same frames as an
uninterrupted run: bit-identical on the CPU); ``--resume --frames N`` extends it.
``run.json`` is written when the run starts, after every frame and at the end.
SIGINT and SIGTERM let the frame in progress finish (a second one stops at once).

Exit codes (:mod:`turbsph.pipelines.errors`): 0 success; 1 internal error (a bug: the
one-line message names the exception; set TURBSPH_DEBUG=1 for the traceback); 2
bad input (scene, options, mesh files, output folder, device); 3 the simulation
went unstable (every good frame is kept); 4 output could not be written (disk
full, permissions; earlier frames are kept); 130 stopped by SIGINT; 143 stopped
by SIGTERM. Errors are one line on stderr, never a traceback; warnings are one
line each (``turbsph: warning: ...``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from importlib import metadata
from pathlib import Path
from typing import Optional, Sequence

from turbsph.pipelines.bench import add_bench_commands, run_bench_command
from turbsph.pipelines.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_OUTPUT,
    EXIT_TERMINATED,
    EXIT_UNSTABLE,
    CliError,
    OneLineParser,
)
from turbsph.pipelines.figure_cli import add_analyze_command, add_figure_command, run_figure_command

_Parser = OneLineParser  # the parser class of every subcommand (usage errors: one line, exit 2)


def _version() -> str:
    try:
        return metadata.version("turbsph")
    except metadata.PackageNotFoundError:
        return "0.1.0+source"


def add_run_command(sub) -> None:
    """Register ``run`` on the CLI's subparsers ``sub``."""
    run = sub.add_parser("run", help="simulate a scene and write a VTK series")
    run.add_argument("scene", nargs="?", help="scene file (TOML), e.g. sample_scenes/dam_break.toml (none with --resume)")
    run.add_argument("--out", help="run folder (default: the scene's output.directory, else runs/<name>)")
    run.add_argument("--device", choices=["cpu", "cuda"], help="compute device (default: cuda when present)")
    run.add_argument("--frames", type=int, help="number of frames to simulate (overrides output.frames; with --resume: extend the run to N frames)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a scene key, e.g. --set particles.spacing=0.01")
    run.add_argument("--overwrite", action="store_true", help="replace an existing series in the run folder")
    run.add_argument("--quiet", action="store_true", help="no progress display")
    run.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its last checkpoint (takes no SCENE, --out, --set; --frames N extends it)")
    run.add_argument("--conventional", action="store_true",
                     help="the scene's conventional twin: no Hermite, no vorticity scales (" + ", ".join(CONVENTIONAL_OVERRIDES) + "); run folder runs/<name>_conventional")
    run.add_argument("--preview", action="store_true", help="write RUN_DIR/preview.png of the last frame when the run ends (headless, a few seconds)")
    run.add_argument("--surface", action="store_true",
                     help="when the run ends, a water surface mesh per frame: <name>_surface.pvd of .vtp frames (needs pysplashsurf; about 1 s per 24k-particle frame on a CPU)")
    run.add_argument("--checkpoint-every", type=int, default=10, metavar="N", help="write RUN_DIR/checkpoint.npz every N frames (default 10; 0: never)")
    run.add_argument("--step-loop", choices=["auto", "graph", "host"], default="auto",
                     help="auto (default: captured step graphs on CUDA, the host loop on the CPU), graph, or host")


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _show_warning(message, category, filename, lineno, file=None, line=None):  # warnings.showwarning
    print(f"turbsph: warning: {_one_line(message)}", file=sys.stderr)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    debug = os.environ.get("TURBSPH_DEBUG", "") not in ("", "0")
    saved_showwarning = warnings.showwarning
    if not debug:
        warnings.showwarning = _show_warning
    try:
        args = parser.parse_args(argv)
        if args.command in COMMANDS:
            return COMMANDS[args.command][1](args)
        parser.print_help()
        return EXIT_OK
    except CliError as err:
        print(f"turbsph: error: {_one_line(err)}", file=sys.stderr)
        return err.code
    except KeyboardInterrupt:
        print("turbsph: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:  # a bug: still one line, unless TURBSPH_DEBUG asks for the traceback
        if debug:
            raise
        print(
            f"turbsph: error: internal error: {type(err).__name__}: {_one_line(err) or '(no message)'} "
            "(please report it; TURBSPH_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        warnings.showwarning = saved_showwarning


# ------------------------------------------------------------------ run


def _lock_run_folder(path: Path):
    """An exclusive lock on the run folder for this process's lifetime (released by the OS if it dies).

    Two runs (or a run and a --resume) writing into one folder would interleave frames.
    Returns the open lock file; keep it referenced while the run goes on.
    """
    import fcntl

    if path.exists() and not path.is_dir():
        raise CliError(f"output folder {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        handle = open(path / ".turbsph.lock", "a")  # append: an existing lock file is not touched
    except OSError as err:
        raise CliError(f"output folder {path} is not writable: {err.strerror or err}") from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise CliError(f"output folder {path} is in use by another turbsph run; wait for it or choose another --out") from None
    return handle


def _prepare_out_dir(path: Path, series_name: str, overwrite: bool) -> None:
    """Make sure ``path`` can take a new run of ``series_name``: writable, and holding no run unless ``overwrite``."""
    try:
        if path.exists() and not path.is_dir():
            raise CliError(f"output folder {path} exists and is not a folder")
    except OSError as err:
        raise CliError(f"output folder {path} cannot be used: {err.strerror or err}") from None
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".turbsph_write_probe"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as err:
        raise CliError(f"output folder {path} is not writable: {err.strerror or err}") from None
    existing = path / f"{series_name}.pvd"
    try:
        if existing.exists() and not overwrite:
            resume = f", 'turbsph run --resume {path}' to continue it" if (path / "checkpoint.npz").is_file() else ""
            raise CliError(f"output folder {path} already holds a series ({existing.name}); pass --overwrite to replace it{resume} or choose another --out")
        other = _other_scene_in(path, series_name)
        if other is not None and not overwrite:
            raise CliError(f"output folder {path} holds a run of another scene ({other!r}); pass --overwrite to replace it or choose another --out")
        if overwrite:
            for old in path.glob(f"{series_name}_*.vtu"):
                old.unlink()
            stale = path / "checkpoint.npz"  # the replaced run's: --resume must not continue it
            if stale.is_file():
                stale.unlink()
    except OSError as err:
        raise CliError(f"cannot use {existing} in output folder {path}: {err.strerror or err}") from None


def _other_scene_in(path: Path, series_name: str) -> Optional[str]:
    """The name of another scene whose run is in ``path`` (from its run.json, else its series index), else None."""
    record = path / "run.json"
    if record.is_file():
        scene = _read_json(record).get("scene")
        name = scene.get("name") if isinstance(scene, dict) else None
        if name and name != series_name:
            return str(name)
        if name == series_name:
            return None
    ours = {series_name, f"{series_name}_kernels", f"{series_name}_surface"}
    others = sorted(p.stem for p in path.glob("*.pvd") if p.stem not in ours and not p.stem.endswith(("_kernels", "_surface")))
    return others[0] if others else None


class Progress:
    """Frame, simulated time, particles, steps/s, particle-steps/s and ETA on stderr."""

    def __init__(self, total_frames: int, quiet: bool, first_frame: int = 0):
        self.total = total_frames
        self.first = first_frame  # frames before it were done by an earlier (resumed) run
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.t_start = time.perf_counter()
        self.open_line = False  # a tty progress line without its newline yet

    def update(self, frame: int, sim_time: float, particles: int, steps: int, seconds: float) -> None:
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.t_start
        rate = steps / seconds if seconds > 0 else 0.0
        eta = elapsed / max(frame - self.first, 1) * (self.total - frame)
        line = (
            f"frame {frame}/{self.total}  t={sim_time:.4f} s  {particles:,} particles  "
            f"{_rate_text(rate)} steps/s  {rate * particles:.3g} particle-steps/s  ETA {_hms(eta)}"
        )
        if self.tty:
            self.open_line = frame < self.total
            print("\r" + line + "   ", end="" if self.open_line else "\n", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def end_line(self) -> None:
        """End a pending tty progress line, so that a message after it starts a line of its own."""
        if self.open_line:
            print(file=sys.stderr, flush=True)
            self.open_line = False


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


# Lines the Warp native library prints on its own (C stderr) that the CLI replaces with its own message.
_NATIVE_NOISE = ("Warp CUDA warning: Could not find or load the NVIDIA CUDA driver",)


@contextlib.contextmanager
def _filtered_native_stderr(drop: Sequence[str] = _NATIVE_NOISE):
    """Capture what native code writes to file descriptor 2 and pass on all but the ``drop`` lines."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # stderr is not a real file (embedded use)
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), fd)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, fd)
            os.close(saved)
            capture.seek(0)
            for line in capture.read().decode("utf-8", "replace").splitlines():
                if line.strip() and not line.startswith(tuple(drop)):
                    print(line, file=sys.stderr)


def _init_warp():
    """Import and initialise Warp without its banner, module-load lines or driver noise."""
    import warp as wp

    wp.config.log_level = getattr(wp, "LOG_WARNING", 30)  # Warp >= 1.10: no banner, no "Module ... load" lines
    wp.config.quiet = True  # older Warp
    with _filtered_native_stderr():
        wp.init()
    return wp


def _resolve_device(requested: Optional[str]) -> str:
    wp = _init_warp()
    if requested is None:
        return "cuda" if wp.is_cuda_available() else "cpu"
    if requested == "cuda" and not wp.is_cuda_available():
        raise CliError("--device cuda: no CUDA device is available here (use --device cpu)")
    return requested


def _rate_text(per_second: float) -> str:
    """A rate with useful precision: 1,459 / 63.4 / 4.12 / 0.231."""
    if per_second >= 100:
        return f"{per_second:,.0f}"
    if per_second >= 10:
        return f"{per_second:.1f}"
    if per_second >= 1:
        return f"{per_second:.2f}"
    return f"{per_second:.3g}"


def _bytes_text(size: float) -> str:
    """1.2 GB, 340 MB, 12 kB (decimal units, as ``df -H``)."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{int(size)} B"


def _folder_bytes(folder: Path) -> int:
    """Bytes of the files directly in ``folder`` (a run folder has no subfolders)."""
    total = 0
    with os.scandir(folder) as entries:
        for entry in entries:
            try:
                if entry.is_file(follow_symlinks=False):
                    total += entry.stat(follow_symlinks=False).st_size
            except OSError:
                pass
    return total


class StopSignals:
    """SIGINT and SIGTERM during a run (a context manager).

    Inside :meth:`finishing_frames` the first signal only asks the frame loop to
    stop after the frame in progress (``requested`` holds its number), so every
    frame started is written and a checkpoint taken; a second signal, or one
    outside it (building the scene, compiling kernels), raises :class:`RunStopped`
    at once. Handlers are installed in the main thread only and restored on exit.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.requested: Optional[int] = None
        self._graceful = False
        self._saved: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self._saved[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc):
        for signum, handler in self._saved.items():
            signal.signal(signum, handler)
        self._saved.clear()
        return False

    @contextlib.contextmanager
    def finishing_frames(self):
        self._graceful = True
        try:
            yield
        finally:
            self._graceful = False

    def _handle(self, signum, frame):
        first = self.requested is None
        self.requested = signum
        if not (first and self._graceful):
            raise RunStopped(signum)


class RunStopped(BaseException):
    """The run was stopped by a signal at once (not between frames); ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _stop_exit_code(signum: int) -> int:
    return EXIT_INTERRUPTED if signum == signal.SIGINT else EXIT_TERMINATED if signum == signal.SIGTERM else 128 + signum


def _scene_from_arguments(args):
    """The scene of ``turbsph run SCENE [--set ...] [--frames N] [--conventional]``, its file and overrides."""
    from turbsph.solver.scene import SceneError, load_scene

    if args.scene is None:
        raise CliError("turbsph run: the following arguments are required: scene (or --resume RUN_DIR)")
    overrides = list(args.overrides)
    if args.conventional:
        overrides += list(CONVENTIONAL_OVERRIDES)
    if args.frames is not None:
        if args.frames < 0:
            raise CliError(f"--frames must be >= 0, got {args.frames}")
        overrides.append(f"output.frames={args.frames}")
    try:
        scene = load_scene(args.scene, overrides)
    except SceneError as err:
        raise CliError(f"{args.scene}: {err}") from None
    except OSError as err:  # e.g. a mesh file name too long for the file system
        raise CliError(f"{args.scene}: cannot read {err.filename or 'a file it names'}: {err.strerror or err}") from None
    except Exception as err:  # the loader choked on this input: still bad input, still one line
        raise CliError(f"{args.scene}: cannot load the scene ({type(err).__name__}: {err})") from None
    return scene, args.scene, overrides


# the conventional twin of a scene of the method: ``turbsph run SCENE --conventional``
CONVENTIONAL_OVERRIDES = (
    "turbulence.hermite=false",
    "turbulence.large.k=0",
    "turbulence.normal.k=0",
    "turbulence.small.k=0",
)


def _default_run_folder(scene, conventional: bool) -> Path:
    """The scene's run folder (``output.directory``, else ``runs/<name>``), ``..._conventional`` for the twin."""
    folder = Path(scene.run_directory)
    return folder.with_name(f"{folder.name}_conventional") if conventional else folder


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
            return _stop_exit_code(stop.signum)


def _run(args, signals: StopSignals) -> int:
    every = args.checkpoint_every
    if args.surface:
        _check_surface_available()
    ck = None
    if args.resume is not None:
        ck, scene, scene_file, overrides = _resume_point(args)
    else:
        scene, scene_file, overrides = _scene_from_arguments(args)

    requested = args.device
    if ck is not None and requested is None:  # continue on the kind of device the checkpoint was written on
        kind = "cuda" if str(ck.meta.get("device", "")).startswith("cuda") else "cpu"
        requested = kind if kind == "cpu" or _init_warp().is_cuda_available() else None
    device = _resolve_device(requested)
    if ck is not None and not str(ck.meta.get("device", "")).startswith(device):
        print(f"turbsph: warning: the checkpoint was written on {ck.meta.get('device')}; continuing on {device}, so frames after it may differ in the last bits", file=sys.stderr)
    if ck is None:
        out = Path(args.out) if args.out else _default_run_folder(scene, args.conventional)
        lock = _lock_run_folder(out)
        _prepare_out_dir(out, scene.name, args.overwrite)
    else:
        out = Path(args.resume)
        lock = _lock_run_folder(out)

    from turbsph.solver.checkpoint import CheckpointError, write_checkpoint
    from turbsph.solver.geometry import GeometryError
    from turbsph.solver.simulation import Simulation, SimulationError
    from turbsph.vtk_io import FrameWriteError, FrameWriter, write_obstacles

    try:
        graph = {"auto": None, "graph": True, "host": False}[args.step_loop]
        sim = Simulation(scene, device=device, graph=graph) if ck is None else _restore(ck, scene, device, graph)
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
            _drop_frames_after(out, [scene.name] + ([f"{scene.name}_kernels"] if kernel_writer else []), first, timings_path)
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
            f"turbsph {_version()}: {scene.name} ({scene.solver.method}) on {sim.device}, {sim.particle_count:,} fluid + "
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
                    _print_disk_estimate(out, [w for w in (writer, kernel_writer) if w is not None], frame.index, frames)
                progress.update(frame.index, frame.time, frame.particle_count, stats.steps, stats.wall_seconds)
                checkpoint(frame.index)
                record.write("running", None, last_good)
        writer.close()
        if kernel_writer is not None:
            kernel_writer.close()
    except SimulationError as err:
        _close_quietly(writer)
        _close_quietly(kernel_writer)
        progress.end_line()
        failed = writer.error  # a frame handed over before the detector fired may itself have failed to write
        if failed is not None and failed.frame_index is not None:
            last_good = min(last_good, failed.frame_index - 1)
        kept = _kept_frames(last_good, out)
        print(f"turbsph: error: {_one_line(err)}; {kept}", file=sys.stderr)
        code = EXIT_UNSTABLE
    except (FrameWriteError, OSError) as err:
        _close_quietly(writer)
        _close_quietly(kernel_writer)
        progress.end_line()
        if isinstance(err, FrameWriteError) and isinstance(err.__cause__, SimulationError):
            # a frame's copy, assembled on the writer thread, was not finite: the frames before it are on disk
            last_good = (err.frame_index if err.frame_index is not None else last_good + 1) - 1
            kept = _kept_frames(last_good, out)
            print(f"turbsph: error: {_one_line(err.__cause__)}; {kept}", file=sys.stderr)
            code = EXIT_UNSTABLE
        else:
            print(f"turbsph: error: {_one_line(err)}", file=sys.stderr)
            code = EXIT_OUTPUT
    except RunStopped as stop:  # a second signal, or one outside the loop: stop now, keep what is on disk
        _close_quietly(writer)
        _close_quietly(kernel_writer)
        progress.end_line()
        failed = writer.error if writer is not None else None
        if failed is not None and failed.frame_index is not None:
            last_good = min(last_good, failed.frame_index - 1)
        code = _stop_exit_code(stop.signum)
        record.write("stopped", code, last_good, stopped_by=str(stop))
        print(_stopped_line(str(stop), last_good, frames, out, record.checkpoint_frame), file=sys.stderr)
        return code
    except BaseException as err:  # interrupted, or a bug: keep what was written, record the run, then report
        _close_quietly(writer)
        _close_quietly(kernel_writer)
        progress.end_line()
        record.write("failed", EXIT_INTERRUPTED if isinstance(err, KeyboardInterrupt) else EXIT_INTERNAL, last_good)
        raise
    if code == EXIT_OK and signals.requested is not None and last_good < frames:
        name = signal.Signals(signals.requested).name
        code = _stop_exit_code(signals.requested)
        record.write("stopped", code, last_good, stopped_by=name)
        print(_stopped_line(name, last_good, frames, out, record.checkpoint_frame), file=sys.stderr)
        return code
    record.write({EXIT_OK: "done", EXIT_UNSTABLE: "unstable"}.get(code, "failed"), code, last_good)
    if code == EXIT_OK:
        progress.end_line()
        preview = _write_preview(out, scene, last_good) if args.preview else None
        if args.surface:
            record.surface_series = _write_surfaces(out, scene.name, scene.particles.spacing, scene.fluid.rest_density,
                                                    scene.output.compressor, args.quiet)
            record.write("done", code, last_good)
        if not args.quiet:
            _print_summary(out, scene, progress, totals, last_good, first, preview)
    return code


def _check_surface_available() -> None:
    from turbsph.pipelines.surface import SurfaceError, check_available

    try:
        check_available()
    except SurfaceError as err:
        raise CliError(str(err)) from None


def _write_surfaces(out: Path, series_name: str, spacing: float, rest_density: float, compressor: str, quiet: bool) -> str:
    """The surface series of a run folder (frames that lack one); its file name. Failures: one line, exit 4."""
    from turbsph.pipelines.surface import SurfaceError, print_progress, write_surface_series

    try:
        pvd = write_surface_series(out, series_name, spacing=spacing, rest_density=rest_density, compressor=compressor,
                                   progress=None if quiet else print_progress)
    except SurfaceError as err:
        raise CliError(str(err)) from None
    except OSError as err:
        raise CliError(f"cannot write the surface series in {out}: {err}", EXIT_OUTPUT) from None
    if not quiet:
        print(f"turbsph: surface series {pvd}", file=sys.stderr)
    return pvd.name


def add_surface_command(sub) -> None:
    """Register ``surface``: the water surface of every frame of a finished run (pysplashsurf)."""
    surface = sub.add_parser("surface", help="a water surface mesh per frame of a run (<name>_surface.pvd; needs pysplashsurf)",
                             description="Reconstruct the water surface of every frame of a run folder with pysplashsurf "
                                         "(frames that have one are kept unless --redo) and list them in <name>_surface.pvd.")
    surface.add_argument("run_dir", metavar="RUN_DIR", help="a run folder written by 'turbsph run'")
    surface.add_argument("--redo", action="store_true", help="reconstruct every frame again")
    surface.add_argument("--quiet", action="store_true", help="no progress lines")


def cmd_surface(args) -> int:
    """``turbsph surface RUN_DIR``: the surface series from the frames and run.json of a run folder."""
    from turbsph.pipelines.surface import SurfaceError, print_progress, write_surface_series

    _check_surface_available()
    folder = Path(args.run_dir)
    if not folder.is_dir():
        raise CliError(f"{folder}: no such run folder")
    scene = _read_json(folder / "run.json").get("scene")
    if not isinstance(scene, dict) or not scene.get("name"):
        raise CliError(f"{folder}: no run.json with a scene (is this a folder written by 'turbsph run'?)")
    try:
        spacing = float(scene["particles"]["spacing"])
        rest_density = float(scene.get("fluid", {}).get("rest_density", 1000.0))
    except (KeyError, TypeError, ValueError):
        raise CliError(f"{folder / 'run.json'}: the scene has no particles.spacing") from None
    lock = _lock_run_folder(folder)  # not while a run writes frames into it
    try:
        pvd = write_surface_series(folder, scene["name"], spacing=spacing, rest_density=rest_density,
                                   compressor=scene.get("output", {}).get("compressor", "lz4"), redo=args.redo,
                                   progress=None if args.quiet else print_progress)
    except SurfaceError as err:
        raise CliError(str(err)) from None
    except OSError as err:
        raise CliError(f"cannot write the surface series in {folder}: {err}", EXIT_OUTPUT) from None
    finally:
        lock.close()
    print(pvd)
    return EXIT_OK


def _stopped_line(signal_name: str, last_good: int, frames: int, out: Path, checkpoint_frame: Optional[int]) -> str:
    """The one line a run stopped by a signal ends with: what is kept, and the command that continues it."""
    kept = f"frames 0..{last_good} of {frames} are kept in {out}" if last_good >= 0 else f"no frame was written to {out}"
    if checkpoint_frame is None:
        return f"turbsph: stopped by {signal_name}: {kept}; it wrote no checkpoint (--checkpoint-every 0), so it cannot be resumed"
    after = "" if checkpoint_frame == last_good else f" from its checkpoint after frame {checkpoint_frame}"
    return f"turbsph: stopped by {signal_name}: {kept}; 'turbsph run --resume {out}' continues it{after}"


class RunTotals:
    """Steps, step wall time and particle-steps summed over the frames this process ran."""

    def __init__(self):
        self.frames = 0
        self.steps = 0
        self.step_seconds = 0.0
        self.particle_steps = 0

    def add(self, steps: int, seconds: float, particles: int) -> None:
        self.frames += 1
        self.steps += steps
        self.step_seconds += seconds
        self.particle_steps += steps * particles


def _print_disk_estimate(out: Path, writers: Sequence, index: int, frames: int) -> None:
    """After frame ``index`` (the first this process simulated): its size times the frames left, against the free space."""
    from turbsph.vtk_io.series import frame_file_name

    for writer in writers:
        writer.flush()
    try:
        per_frame = sum((out / frame_file_name(w.series_name, index)).stat().st_size for w in writers)
        need = _folder_bytes(out) + per_frame * (frames - index)
        free = shutil.disk_usage(out).free
    except OSError:
        return
    more = per_frame * (frames - index)
    line = (f"turbsph: frame {index} is {_bytes_text(per_frame)}; the run will take about {_bytes_text(need)} in {out} "
            f"({_bytes_text(free)} free)")
    if more > free:
        line = (f"turbsph: warning: the {frames - index} frames left need about {_bytes_text(more)} but the disk of {out} has "
                f"{_bytes_text(free)} free; the run will stop (exit 4) when it is full")
    print(line, file=sys.stderr, flush=True)


def _print_summary(out: Path, scene, progress, totals: RunTotals, last_good: int, first: int, preview: Optional[Path]) -> None:
    """Wall time, frames, steps, particle-steps/s, disk used, the output and how to open it (stderr)."""
    progress.end_line()
    wall = time.perf_counter() - progress.t_start
    rate = totals.particle_steps / totals.step_seconds if totals.step_seconds > 0 else 0.0
    steps_rate = totals.steps / totals.step_seconds if totals.step_seconds > 0 else 0.0
    done = f"frames {first + 1}..{last_good}" if first else f"{last_good} frames"
    pvd = out / f"{scene.name}.pvd"
    print(
        f"turbsph: done: {done} ({last_good / scene.output.frame_rate:.4g} s simulated) in {_hms(wall)}, {totals.steps:,} steps "
        f"({_rate_text(steps_rate)} steps/s, {rate:.3g} particle-steps/s), {_bytes_text(_folder_bytes(out))} in {out}",
        file=sys.stderr,
    )
    print(f"turbsph: open it in ParaView: paraview {pvd}", file=sys.stderr)
    if preview is not None:
        print(f"turbsph: preview of frame {last_good}: {preview}", file=sys.stderr)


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
        print(f"turbsph: warning: no preview written ({type(err).__name__}: {_one_line(err)})", file=sys.stderr)
        return None
    return target


def _kept_frames(last_good: int, out) -> str:
    """What an interrupted run leaves on disk, for its one-line error."""
    return f"frames 0..{last_good} are kept in {out}" if last_good >= 0 else f"no frame was written to {out}"


TIMINGS_HEADER = ["frame", "time", "steps", "wall_seconds", "particles", "pressure_iterations"]


def _resume_point(args):
    """The checkpoint of ``--resume RUN_DIR`` and the scene stored in it (refusing what does not fit, in one line).

    ``--frames N`` extends the run: the stored scene's ``output.frames`` becomes N (N at least the frames done).
    """
    from turbsph.solver.checkpoint import CheckpointError, read_checkpoint, scene_of

    given = [name for name, value in (("SCENE", args.scene), ("--out", args.out), ("--set", args.overrides), ("--overwrite", args.overwrite),
                                      ("--conventional", args.conventional)) if value]
    if given:
        raise CliError(f"--resume continues a run as it was started (its checkpoint holds the scene); it takes no {', '.join(given)}")
    if args.frames is not None and args.frames < 0:
        raise CliError(f"--frames must be >= 0, got {args.frames}")
    folder = Path(args.resume)
    try:
        if not folder.is_dir():
            raise CliError(f"--resume: run folder {folder} not found" if not folder.exists() else f"--resume: {folder} is not a folder")
        ck = read_checkpoint(folder)
        scene = scene_of(ck)
    except CheckpointError as err:
        raise CliError(str(err)) from None
    except OSError as err:
        raise CliError(f"--resume: cannot read {folder}: {err.strerror or err}") from None
    if not 0 <= ck.frame_index <= scene.output.frames:
        raise CliError(f"checkpoint {ck.path} is at frame {ck.frame_index}, outside the run's 0..{scene.output.frames}")
    _check_series_before(folder, scene.name, ck.frame_index)
    overrides = list(ck.meta.get("overrides") or [])
    if args.frames is not None and args.frames != scene.output.frames:
        if args.frames < ck.frame_index:
            raise CliError(f"--resume {folder} --frames {args.frames}: the run's checkpoint is after frame {ck.frame_index}; "
                           f"--frames must be at least {ck.frame_index} (frames are never dropped on resume)")
        ck.meta["run_frames"] = scene.output.frames  # what the run was started for (_restore sizes emitters from it)
        ck.meta["scene"]["output"]["frames"] = args.frames  # the stored scene, extended (or shortened to what is not yet done)
        try:
            scene = scene_of(ck)
        except CheckpointError as err:
            raise CliError(f"--frames {args.frames}: {err}") from None
        overrides = [o for o in overrides if not o.replace(" ", "").startswith("output.frames=")] + [f"output.frames={args.frames}"]
    return ck, scene, ck.meta.get("scene_file"), overrides


def _restore(ck, scene, device: str, graph):
    """A Simulation of the checkpoint's scene (``ck.meta`` perhaps extended to more frames) with its state loaded.

    More frames can mean more particle slots (emitters emit for longer): the state is stored at the
    particle count, so the stored capacity is raised by what the emitters emit after the old end.
    """
    from turbsph.solver.checkpoint import Checkpoint, restore_simulation

    arrays = ck.arrays
    old_frames = int(ck.meta.get("run_frames", scene.output.frames))
    if scene.emitters and not scene.particles.capacity and scene.output.frames > old_frames:
        import numpy as np

        from turbsph.solver.emitter import emitted_by

        rate, spacing = scene.output.frame_rate, scene.particles.spacing
        more = sum(emitted_by(em, spacing, scene.output.frames / rate) - emitted_by(em, spacing, old_frames / rate) for em in scene.emitters)
        if more > 0:
            arrays = dict(arrays)
            arrays["sim.capacity"] = np.array(int(np.asarray(arrays["sim.capacity"])) + more, dtype=np.int64)
            arrays["emitter.capacity_reached"] = np.array(False)
    return restore_simulation(Checkpoint(path=ck.path, meta=ck.meta, arrays=arrays), device=device, graph=graph)


def _check_series_before(folder: Path, series_name: str, last: int) -> None:
    """The series must hold frames 0..last (the checkpoint was written after they were on disk)."""
    from turbsph.vtk_io import read_pvd
    from turbsph.vtk_io.series import frame_index_from_name

    pvd = folder / f"{series_name}.pvd"
    try:
        listed = {frame_index_from_name(series_name, e.file): e.file for e in read_pvd(pvd)} if pvd.is_file() else {}
        missing = [i for i in range(last + 1) if i not in listed or not (folder / listed[i]).is_file()]
    except (OSError, ValueError) as err:
        raise CliError(f"--resume: cannot read the series index {pvd}: {err}") from None
    if missing:
        shown = ", ".join(map(str, missing[:5])) + (", ..." if len(missing) > 5 else "")
        raise CliError(f"--resume: {pvd} lacks frame(s) {shown} before the checkpoint's frame {last}; the run folder was changed, start the run again")


def _drop_frames_after(folder: Path, series_names: Sequence[str], last: int, timings_path: Path) -> None:
    """Remove what a stopped run wrote after frame ``last``: frame files, temporary files, timing rows."""
    from turbsph.vtk_io.series import frame_index_from_name

    for entry in folder.iterdir():
        name = entry.name
        stale = name.startswith(".") and name.endswith(".tmp")  # left by a killed writer
        stale = stale or any((frame_index_from_name(s, name) or -1) > last for s in series_names)
        if stale and entry.is_file():
            entry.unlink()
    rows = []
    if timings_path.is_file():
        with open(timings_path, newline="") as fh:
            rows = [r for r in csv.reader(fh)][1:]
    keep = [r for r in rows if len(r) == len(TIMINGS_HEADER) and r[0].isdigit() and int(r[0]) <= last]
    tmp = timings_path.with_name(f".{timings_path.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        table = csv.writer(fh)
        table.writerow(TIMINGS_HEADER)
        table.writerows(keep)
    os.replace(tmp, timings_path)


def _close_quietly(writer) -> None:
    if writer is None:
        return
    try:
        writer.close()
    except Exception:  # the first error has been reported already
        pass


def _read_json(path: Path) -> dict:
    """A JSON object from ``path``; {} where it is missing or unreadable."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


class RunRecord:
    """``RUN_DIR/run.json``: the scene as run, device, step loop, particle counts and how far the run got.

    Written (atomically) when the run starts, after every frame (``status`` "running") and when it
    ends ("done", "unstable", "stopped" with ``stopped_by``, or "failed"), with its ``exit_code``.
    """

    def __init__(self, out: Path, scene, sim, resumed_after: Optional[int] = None):
        self.out = out
        self.scene = scene
        self.sim = sim
        self.resumed_after = resumed_after
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        previous = _read_json(out / "run.json") if resumed_after is not None else {}
        self.domain_walls: Optional[str] = previous.get("domain_walls")  # written once, by the run that started
        self.obstacle_files: list = list(previous.get("obstacle_files", []))
        self.surface_series: Optional[str] = previous.get("surface_series")
        self.checkpoint_frame: Optional[int] = resumed_after  # the frame the newest checkpoint follows
        self._scene_dict = None

    def write(self, status: str, code: Optional[int], last_good: int, **extra) -> None:
        """Replace run.json; an unwritable folder is not an error here (the frames report it)."""
        from turbsph.solver.scene import scene_to_dict

        if self._scene_dict is None:
            self._scene_dict = scene_to_dict(self.scene)
        sim = self.sim
        record = {
            "turbsph": _version(),
            "status": status,
            "scene": self._scene_dict,
            "device": str(sim.device),
            "step_loop": "graph" if sim.use_graph else f"host ({sim.graph_reason})" if getattr(sim, "graph_reason", None) else "host",
            "fluid_particles": sim.particle_count,
            "boundary_particles": int(sim.boundary_count),
            "frames": self.scene.output.frames,
            "frames_done": max(last_good, 0),  # the last frame written (0: only the initial state)
            "frames_written": last_good + 1,
            "checkpoint_frame": self.checkpoint_frame,
            "started": self.started,
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "exit_code": code,
        }
        record["obstacle_files"] = self.obstacle_files
        if self.surface_series:
            record["surface_series"] = self.surface_series
        if self.domain_walls:
            record["domain_walls"] = self.domain_walls
        if self.resumed_after is not None:
            record["resumed_after_frame"] = self.resumed_after
        record.update(extra)
        try:
            tmp = self.out / ".run.json.tmp"
            tmp.write_text(json.dumps(record, indent=2))
            os.replace(tmp, self.out / "run.json")
        except OSError:
            pass


# ------------------------------------------------------------------ the command table


def _run_bench(args) -> int:
    """``turbsph bench NAME ...``; ``turbsph bench`` alone prints the CLI's help."""
    if not getattr(args, "bench", None):
        build_parser().print_help()
        return EXIT_OK
    return run_bench_command(args)


# The CLI's subcommands: name -> (register it on the subparsers, run a parsed command -> exit code).
COMMANDS = {
    "run": (add_run_command, cmd_run),
    "bench": (lambda sub: add_bench_commands(sub, _Parser), _run_bench),
    "figure": (add_figure_command, run_figure_command),
    "analyze": (add_analyze_command, run_figure_command),
    "surface": (add_surface_command, cmd_surface),
}


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="turbsph", description="SPH water simulation with multi-scale turbulence (Warp).")
    parser.add_argument("--version", action="version", version=f"turbsph {_version()}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for register, _ in COMMANDS.values():
        register(sub)
    return parser


if __name__ == "__main__":
    sys.exit(main())
