"""The ``turbsph`` command line.

    turbsph run SCENE [--out DIR] [--device cpu|cuda] [--frames N] [--set key.path=value ...] [--overwrite] [--quiet]
    turbsph --version

Exit codes: 0 success; 1 internal error (a bug: the one-line message names the
exception; set TURBSPH_DEBUG=1 for the traceback); 2 bad input (scene, options,
mesh files, output folder, device); 3 the simulation went unstable (every good
frame is kept); 4 output could not be written (disk full, permissions; earlier
frames are kept); 130 interrupted. Errors are one line on stderr, never a
traceback; warnings are one line each (``turbsph: warning: ...``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import sys
import tempfile
import time
import warnings
from importlib import metadata
from pathlib import Path
from typing import Optional, Sequence

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_UNSTABLE = 3
EXIT_OUTPUT = 4
EXIT_INTERRUPTED = 130


class CliError(Exception):
    """A user-facing error with its exit code."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


def _version() -> str:
    try:
        return metadata.version("turbsph")
    except metadata.PackageNotFoundError:
        return "0.1.0+source"


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise CliError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="turbsph", description="SPH water simulation with multi-scale turbulence (Warp).")
    parser.add_argument("--version", action="version", version=f"turbsph {_version()}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    run = sub.add_parser("run", help="simulate a scene and write a VTK series")
    run.add_argument("scene", help="scene file (TOML), e.g. sample_scenes/dam_break.toml")
    run.add_argument("--out", help="run folder (default: the scene's output.directory, else runs/<name>)")
    run.add_argument("--device", choices=["cpu", "cuda"], help="compute device (default: cuda when present)")
    run.add_argument("--frames", type=int, help="number of frames to simulate (overrides output.frames)")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a scene key, e.g. --set particles.spacing=0.01")
    run.add_argument("--overwrite", action="store_true", help="replace an existing series in the run folder")
    run.add_argument("--quiet", action="store_true", help="no progress display")
    return parser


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
        if args.command == "run":
            return cmd_run(args)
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


def _prepare_out_dir(path: Path, series_name: str, overwrite: bool) -> None:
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
            raise CliError(f"output folder {path} already holds a series ({existing.name}); pass --overwrite to replace it or choose another --out")
        if overwrite:
            for old in path.glob(f"{series_name}_*.vtu"):
                old.unlink()
    except OSError as err:
        raise CliError(f"cannot use {existing} in output folder {path}: {err.strerror or err}") from None


class Progress:
    """Frame, simulated time, particles, steps/s, particle-steps/s and ETA on stderr."""

    def __init__(self, total_frames: int, quiet: bool):
        self.total = total_frames
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.t_start = time.perf_counter()
        self.open_line = False  # a tty progress line without its newline yet

    def update(self, frame: int, sim_time: float, particles: int, steps: int, seconds: float) -> None:
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.t_start
        rate = steps / seconds if seconds > 0 else 0.0
        eta = elapsed / max(frame, 1) * (self.total - frame)
        line = (
            f"frame {frame}/{self.total}  t={sim_time:.4f} s  {particles:,} particles  "
            f"{rate:,.0f} steps/s  {rate * particles:.3g} particle-steps/s  ETA {_hms(eta)}"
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


def cmd_run(args) -> int:
    from solver.scene import SceneError, load_scene

    overrides = list(args.overrides)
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

    device = _resolve_device(args.device)
    out = Path(args.out or scene.run_directory)
    _prepare_out_dir(out, scene.name, args.overwrite)

    from solver.geometry import GeometryError
    from solver.simulation import Simulation, SimulationError
    from vtk_io import FrameWriteError, FrameWriter, write_obstacles

    try:
        sim = Simulation(scene, device=device)
    except (GeometryError, SimulationError) as err:
        raise CliError(str(err)) from None
    except MemoryError:
        raise CliError("not enough memory for this scene; use a larger particles.spacing") from None

    frames = scene.output.frames
    progress = Progress(frames, args.quiet)
    timings_path = out / "timings.csv"
    code = EXIT_OK
    writer = None
    kernel_writer = None
    try:
        writer = FrameWriter(out, series_name=scene.name, compressor=scene.output.compressor)
        if sim.writes_kernel_series:
            kernel_writer = FrameWriter(out, series_name=f"{scene.name}_kernels", compressor=scene.output.compressor)
        meshes = sim.obstacle_meshes()
        if meshes:
            write_obstacles(out, meshes)
    except (FrameWriteError, OSError) as err:
        _close_quietly(writer)
        raise CliError(f"cannot write to {out}: {err}", EXIT_OUTPUT) from None
    except ValueError as err:  # a series or obstacle name that cannot be a file name
        _close_quietly(writer)
        raise CliError(f"cannot write the series of scene {scene.name!r} to {out}: {err}") from None
    if not args.quiet:
        print(
            f"turbsph {_version()}: {scene.name} ({scene.solver.method}) on {sim.device}, {sim.particle_count:,} fluid + "
            f"{len(sim.boundary_x):,} boundary particles, {frames} frames at {scene.output.frame_rate:g}/s -> {out}",
            file=sys.stderr,
        )
    last_good = -1  # index of the last frame handed to the writer
    try:
        with open(timings_path, "w", newline="") as fh:
            table = csv.writer(fh)
            table.writerow(["frame", "time", "steps", "wall_seconds", "particles", "pressure_iterations"])
            writer.write(sim.frame())
            last_good = 0
            for _ in range(frames):
                sim.advance_frame()
                stats = sim.reset_stats()
                frame = sim.frame()
                writer.write(frame)
                if kernel_writer is not None:
                    kernel_writer.write(sim.kernel_frame())
                last_good = frame.index
                table.writerow([frame.index, f"{frame.time:.9g}", stats.steps, f"{stats.wall_seconds:.6f}", frame.particle_count, stats.pressure_iterations])
                fh.flush()
                progress.update(frame.index, frame.time, frame.particle_count, stats.steps, stats.wall_seconds)
        writer.close()
        if kernel_writer is not None:
            kernel_writer.close()
    except SimulationError as err:
        _close_quietly(writer)
        _close_quietly(kernel_writer)
        progress.end_line()
        kept = f"frames 0..{last_good} are kept in {out}" if last_good >= 0 else f"no frame was written to {out}"
        print(f"turbsph: error: {_one_line(err)}; {kept}", file=sys.stderr)
        code = EXIT_UNSTABLE
    except (FrameWriteError, OSError) as err:
        _close_quietly(writer)
        _close_quietly(kernel_writer)
        progress.end_line()
        print(f"turbsph: error: {_one_line(err)}", file=sys.stderr)
        code = EXIT_OUTPUT
    except BaseException as err:  # interrupted, or a bug: keep what was written, record the run, then report
        _close_quietly(writer)
        _close_quietly(kernel_writer)
        progress.end_line()
        _write_run_record(out, scene, sim, device, EXIT_INTERRUPTED if isinstance(err, KeyboardInterrupt) else EXIT_INTERNAL, last_good)
        raise
    _write_run_record(out, scene, sim, device, code, last_good)
    return code


def _close_quietly(writer) -> None:
    if writer is None:
        return
    try:
        writer.close()
    except Exception:  # the first error has been reported already
        pass


def _write_run_record(out: Path, scene, sim, device: str, code: int, last_good: int) -> None:
    from solver.scene import scene_to_dict

    record = {
        "turbsph": _version(),
        "scene": scene_to_dict(scene),
        "device": str(sim.device),
        "fluid_particles": sim.particle_count,
        "boundary_particles": int(len(sim.boundary_x)),
        "frames_done": max(last_good, 0),  # the last frame written (0: only the initial state)
        "frames_written": last_good + 1,
        "exit_code": code,
    }
    try:
        tmp = out / ".run.json.tmp"
        tmp.write_text(json.dumps(record, indent=2))
        os.replace(tmp, out / "run.json")
    except OSError:
        pass


if __name__ == "__main__":
    sys.exit(main())
