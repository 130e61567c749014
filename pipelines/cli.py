"""The ``turbsph`` command line.

    turbsph run SCENE [--out DIR] [--device cpu|cuda] [--frames N] [--set key.path=value ...] [--overwrite] [--quiet]
    turbsph --version

Exit codes: 0 success; 2 bad input (scene, options, mesh files, output folder);
3 the simulation went unstable (every good frame is kept); 4 output could not
be written (disk full, permissions; earlier frames are kept); 130 interrupted.
Errors are one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Optional, Sequence

EXIT_OK = 0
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


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command == "run":
            return cmd_run(args)
        parser.print_help()
        return EXIT_OK
    except CliError as err:
        print(f"turbsph: error: {err}", file=sys.stderr)
        return err.code
    except KeyboardInterrupt:
        print("turbsph: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


# ------------------------------------------------------------------ run


def _prepare_out_dir(path: Path, series_name: str, overwrite: bool) -> None:
    if path.exists() and not path.is_dir():
        raise CliError(f"output folder {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".turbsph_write_probe"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as err:
        raise CliError(f"output folder {path} is not writable: {err.strerror or err}") from None
    existing = path / f"{series_name}.pvd"
    if existing.exists() and not overwrite:
        raise CliError(f"output folder {path} already holds a series ({existing.name}); pass --overwrite to replace it or choose another --out")
    if overwrite:
        for old in path.glob(f"{series_name}_*.vtu"):
            old.unlink()


class Progress:
    """Frame, simulated time, particles, steps/s, particle-steps/s and ETA on stderr."""

    def __init__(self, total_frames: int, quiet: bool):
        self.total = total_frames
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.t_start = time.perf_counter()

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
            print("\r" + line + "   ", end="" if frame < self.total else "\n", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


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

    out = Path(args.out or scene.run_directory)
    _prepare_out_dir(out, scene.name, args.overwrite)

    from solver.geometry import GeometryError
    from solver.simulation import Simulation, SimulationError, default_device
    from vtk_io import FrameWriteError, FrameWriter, write_obstacles

    device = args.device or default_device()
    if device == "cuda":
        import warp as wp

        if not wp.is_cuda_available():
            raise CliError("--device cuda: no CUDA device is available here (use --device cpu)")
    try:
        sim = Simulation(scene, device=device)
    except (GeometryError, SimulationError) as err:
        raise CliError(str(err)) from None
    except MemoryError:
        raise CliError("not enough memory for this scene; use a larger particles.spacing") from None

    frames = scene.output.frames
    progress = Progress(frames, args.quiet)
    if not args.quiet:
        print(
            f"turbsph {_version()}: {scene.name} ({scene.solver.method}) on {sim.device}, {sim.particle_count:,} fluid + "
            f"{len(sim.boundary_x):,} boundary particles, {frames} frames at {scene.output.frame_rate:g}/s -> {out}",
            file=sys.stderr,
        )
    timings_path = out / "timings.csv"
    code = EXIT_OK
    try:
        writer = FrameWriter(out, series_name=scene.name, compressor=scene.output.compressor)
        meshes = sim.obstacle_meshes()
        if meshes:
            write_obstacles(out, meshes)
    except (FrameWriteError, OSError) as err:
        raise CliError(f"cannot write to {out}: {err}", EXIT_OUTPUT) from None
    try:
        with open(timings_path, "w", newline="") as fh:
            table = csv.writer(fh)
            table.writerow(["frame", "time", "steps", "wall_seconds", "particles", "pressure_iterations"])
            writer.write(sim.frame())
            for _ in range(frames):
                sim.advance_frame()
                stats = sim.reset_stats()
                frame = sim.frame()
                writer.write(frame)
                table.writerow([frame.index, f"{frame.time:.9g}", stats.steps, f"{stats.wall_seconds:.6f}", frame.particle_count, stats.pressure_iterations])
                fh.flush()
                progress.update(frame.index, frame.time, frame.particle_count, stats.steps, stats.wall_seconds)
        writer.close()
    except SimulationError as err:
        _close_quietly(writer)
        print(f"turbsph: error: {err}; frames 0..{sim.frame_index - 1} are kept in {out}", file=sys.stderr)
        code = EXIT_UNSTABLE
    except (FrameWriteError, OSError) as err:
        _close_quietly(writer)
        print(f"turbsph: error: {err}", file=sys.stderr)
        code = EXIT_OUTPUT
    except KeyboardInterrupt:
        _close_quietly(writer)
        raise
    _write_run_record(out, scene, sim, device, code)
    return code


def _close_quietly(writer) -> None:
    try:
        writer.close()
    except Exception:  # the first error has been reported already
        pass


def _write_run_record(out: Path, scene, sim, device: str, code: int) -> None:
    from solver.scene import scene_to_dict

    record = {
        "turbsph": _version(),
        "scene": scene_to_dict(scene),
        "device": str(sim.device),
        "fluid_particles": sim.particle_count,
        "boundary_particles": int(len(sim.boundary_x)),
        "frames_done": sim.frame_index,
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
