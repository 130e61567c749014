"""``turbsph surface RUN_DIR`` and ``turbsph run --surface``: the water surface series of a run (pysplashsurf)."""

from __future__ import annotations

from pathlib import Path

from turbsph.pipelines.errors import EXIT_OK, EXIT_OUTPUT, CliError
from turbsph.pipelines.run_folder import lock_run_folder, read_json


def check_surface_available() -> None:
    """A one-line error (exit 2) where pysplashsurf cannot be used here."""
    from turbsph.pipelines.surface import SurfaceError, check_available

    try:
        check_available()
    except SurfaceError as err:
        raise CliError(str(err)) from None


def write_surfaces(out: Path, series_name: str, spacing: float, rest_density: float, compressor: str, quiet: bool,
                   redo: bool = False) -> Path:
    """The surface series of a run folder (frames that lack one; all with ``redo``); its ``.pvd``.

    Failures are one line: exit 2 for what pysplashsurf refuses, 4 where the files cannot be written.
    """
    from turbsph.pipelines.surface import SurfaceError, print_progress, write_surface_series

    try:
        return write_surface_series(out, series_name, spacing=spacing, rest_density=rest_density, compressor=compressor,
                                    redo=redo, progress=None if quiet else print_progress)
    except SurfaceError as err:
        raise CliError(str(err)) from None
    except OSError as err:
        raise CliError(f"cannot write the surface series in {out}: {err}", EXIT_OUTPUT) from None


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
    check_surface_available()
    folder = Path(args.run_dir)
    if not folder.is_dir():
        raise CliError(f"{folder}: no such run folder")
    scene = read_json(folder / "run.json").get("scene")
    if not isinstance(scene, dict) or not scene.get("name"):
        raise CliError(f"{folder}: no run.json with a scene (is this a folder written by 'turbsph run'?)")
    try:
        spacing = float(scene["particles"]["spacing"])
        rest_density = float(scene.get("fluid", {}).get("rest_density", 1000.0))
    except (KeyError, TypeError, ValueError):
        raise CliError(f"{folder / 'run.json'}: the scene has no particles.spacing") from None
    lock = lock_run_folder(folder)  # not while a run writes frames into it
    try:
        pvd = write_surfaces(folder, scene["name"], spacing, rest_density, scene.get("output", {}).get("compressor", "lz4"),
                             args.quiet, redo=args.redo)
    finally:
        lock.close()
    print(pvd)
    return EXIT_OK
