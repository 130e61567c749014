"""Static obstacle surfaces as ``{name}.vtp`` PolyData files beside the frame series."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

from .atomic_files import check_file_stem, ensure_writable_dir
from .encode import build_triangle_mesh, check_compressor, write_vtk_file


def write_obstacles(
    out_dir: str | os.PathLike,
    meshes: Iterable[tuple[str, np.ndarray, np.ndarray]],
    *,
    compressor: str = "lz4",
) -> list[Path]:
    """Write static obstacle surfaces as ``{out_dir}/{name}.vtp`` PolyData files.

    Parameters
    ----------
    out_dir : path-like
        Output folder (usually the frame series' folder), created if needed.
    meshes : iterable of (name, points, triangles)
        ``points`` (m, 3) float, ``triangles`` (k, 3) integer indices into ``points``.
    compressor : {"lz4", "zlib", "none"}
        As for :class:`FrameWriter`.

    Returns
    -------
    list of Path
        The files written, in the order given.

    Raises
    ------
    FrameWriteError
        If the folder or a file cannot be written (one-line message).
    ValueError
        For malformed meshes or names.
    """
    check_compressor(compressor)
    checked = [_check_mesh(name, points, triangles) for name, points, triangles in meshes]
    folder = ensure_writable_dir(out_dir)
    written: list[Path] = []
    for name, points, triangles in checked:
        final_path = folder / f"{name}.vtp"
        write_vtk_file(final_path, lambda: build_triangle_mesh(points, triangles), vtkXMLPolyDataWriter, compressor,
                       what=f"obstacle {name!r}")
        written.append(final_path)
    return written


def _check_mesh(name: str, points: Sequence | np.ndarray,
                triangles: Sequence | np.ndarray) -> tuple[str, np.ndarray, np.ndarray]:
    check_file_stem("obstacle name", str(name))
    points_np = np.ascontiguousarray(points)
    if points_np.dtype.kind not in "f":
        points_np = points_np.astype(np.float32)
    triangles_np = np.asarray(triangles)
    if points_np.ndim != 2 or points_np.shape[1] != 3:
        raise ValueError(f"obstacle {name!r}: points must have shape (m, 3), got {points_np.shape}")
    if triangles_np.ndim != 2 or triangles_np.shape[1] != 3 or triangles_np.dtype.kind not in "iu":
        raise ValueError(
            f"obstacle {name!r}: triangles must be integers of shape (k, 3), "
            f"got {triangles_np.dtype} {triangles_np.shape}"
        )
    if triangles_np.size and (triangles_np.min() < 0 or triangles_np.max() >= len(points_np)):
        raise ValueError(f"obstacle {name!r}: triangle indices outside 0..{len(points_np) - 1}")
    return str(name), points_np, triangles_np.astype(np.int64)
