"""``turbsph run``'s arguments: the parser entry, and the scene and run folder that ``SCENE [--set ...]`` names."""

from __future__ import annotations

from pathlib import Path

from turbsph.pipelines.errors import CliError

# the conventional twin of a scene of the method: ``turbsph run SCENE --conventional``
CONVENTIONAL_OVERRIDES = (
    "turbulence.hermite=false",
    "turbulence.large.k=0",
    "turbulence.normal.k=0",
    "turbulence.small.k=0",
)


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


def scene_from_arguments(args):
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


def default_run_folder(scene, conventional: bool) -> Path:
    """The scene's run folder (``output.directory``, else ``runs/<name>``), ``..._conventional`` for the twin."""
    folder = Path(scene.run_directory)
    return folder.with_name(f"{folder.name}_conventional") if conventional else folder
