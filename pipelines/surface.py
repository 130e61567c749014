"""A water surface mesh per frame (``turbsph run --surface``, ``turbsph surface RUN_DIR``), with pysplashsurf.

Each frame ``<name>_NNNNNN.vtu`` of a run gets ``<name>_surface_NNNNNN.vtp`` (triangles) and the series
``<name>_surface.pvd`` lists them at the frames' times, so ParaView plays the surface beside the particles.
The reconstruction is splashsurf's (SPH colour field on a marching-cubes grid): particle radius = half the
spacing, kernel smoothing length 2 radii (compact support 4 radii = the solver's support radius 2 d),
marching-cubes cells of 0.75 radii, iso value 0.6. pysplashsurf is optional: ``pip install pysplashsurf``.

Measured on this project's 2-core CPU machine on 24,000-particle dam-break frames: the still column (frame 2)
0.85 s (40,000 vertices, 80,000 triangles, 1.4 MB), cells of 0.5 radii 2.5 s (180,000 triangles), 1 radius
0.4 s; the surge against the far wall with spray (frame 40) 1.2 s (164,000 vertices, 327,000 triangles, 5.9 MB;
the particle frame is 1.1 MB).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Callable, Optional

import numpy as np

SURFACE_SUFFIX = "_surface"
#: splashsurf's parameters in multiples of the particle radius (pysplashsurf 0.14 takes them so,
#: whatever its docstring says: absolute values find no neighbours and give one blob per particle)
SMOOTHING_RADII = 2.0
CUBE_RADII = 0.75
ISO_THRESHOLD = 0.6


class SurfaceError(Exception):
    """A surface cannot be made (pysplashsurf missing, a frame unreadable); the message is one line."""


def check_available() -> None:
    """Raise :class:`SurfaceError` (one line, with the install command) if pysplashsurf is not installed."""
    try:
        import pysplashsurf  # noqa: F401
    except ImportError:
        raise SurfaceError("--surface needs the pysplashsurf package: pip install pysplashsurf") from None


def reconstruct(points: np.ndarray, *, spacing: float, rest_density: float = 1000.0,
                cube_radii: float = CUBE_RADII) -> tuple[np.ndarray, np.ndarray]:
    """The water surface around ``points`` (n, 3): vertices (m, 3) float32 and triangles (k, 3) int64."""
    check_available()
    import pysplashsurf

    positions = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if len(positions) == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64)
    result = pysplashsurf.reconstruct_surface(
        positions, particle_radius=0.5 * float(spacing), rest_density=float(rest_density),
        smoothing_length=SMOOTHING_RADII, cube_size=float(cube_radii), iso_surface_threshold=ISO_THRESHOLD,
    )
    vertices = np.asarray(result.mesh.vertices, dtype=np.float32).reshape(-1, 3)
    triangles = np.asarray(result.mesh.triangles).astype(np.int64).reshape(-1, 3)
    return vertices, triangles


def surface_file_stem(series_name: str, index: int) -> str:
    """``dam_break``, 7 -> ``dam_break_surface_000007``."""
    return f"{series_name}{SURFACE_SUFFIX}_{int(index):06d}"


def write_surface_series(run_dir: str | os.PathLike, series_name: str, *, spacing: float, rest_density: float = 1000.0,
                         compressor: str = "lz4", redo: bool = False,
                         progress: Optional[Callable[[int, int, int, float], None]] = None) -> Path:
    """Write ``<name>_surface_NNNNNN.vtp`` for every frame of the run's series that lacks one (all with ``redo``),
    then ``<name>_surface.pvd`` listing them; return the .pvd. ``progress(done, total, triangles, seconds)`` per frame.

    Raises
    ------
    SurfaceError
        pysplashsurf missing, or the series cannot be read (one line).
    OSError, FrameWriteError
        A surface file cannot be written.
    """
    import time

    import pyvista

    from turbsph.vtk_io import write_obstacles
    from turbsph.vtk_io.series import SeriesEntry, frame_index_from_name, read_pvd, write_pvd

    check_available()
    folder = Path(run_dir)
    pvd = folder / f"{series_name}.pvd"
    try:
        entries = read_pvd(pvd)
    except (OSError, ValueError) as err:
        raise SurfaceError(f"cannot read the series {pvd}: {err}") from None
    surface_entries = []
    for done, entry in enumerate(entries, start=1):
        index = frame_index_from_name(series_name, entry.file)
        if index is None:
            continue
        stem = surface_file_stem(series_name, index)
        target = folder / f"{stem}.vtp"
        if redo or not target.is_file():
            started = time.perf_counter()
            try:
                points = np.asarray(pyvista.read(folder / entry.file).points)
            except Exception as err:  # VTK's reader: any failure is this frame's
                raise SurfaceError(f"cannot read frame {folder / entry.file}: {type(err).__name__}: {err}") from None
            vertices, triangles = reconstruct(points, spacing=spacing, rest_density=rest_density)
            write_obstacles(folder, [(stem, vertices, triangles)], compressor=compressor)
            if progress is not None:
                progress(done, len(entries), len(triangles), time.perf_counter() - started)
        surface_entries.append(SeriesEntry(entry.time, target.name))
    target_pvd = folder / f"{series_name}{SURFACE_SUFFIX}.pvd"
    write_pvd(target_pvd, surface_entries)
    return target_pvd


def print_progress(done: int, total: int, triangles: int, seconds: float) -> None:
    """A ``progress`` for :func:`write_surface_series`: one line per frame on stderr."""
    print(f"surface {done}/{total}  {triangles:,} triangles  {seconds:.2f} s", file=sys.stderr, flush=True)


