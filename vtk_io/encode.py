"""Frames and meshes as VTK XML files: numpy arrays wrapped zero-copy in VTK objects, written appended raw.

Particle frames become a vtkUnstructuredGrid with one VTK_VERTEX cell per particle, obstacles a
vtkPolyData of triangles; both are written by VTK's XML writers in appended raw binary mode with
UInt64 headers (see ``research/vtk_output_formats.md`` for the measurements behind these choices).
"""

from __future__ import annotations

import numbers
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np
from vtkmodules.util.numpy_support import numpy_to_vtk
from vtkmodules.vtkCommonCore import (
    VTK_ID_TYPE,
    VTK_UNSIGNED_CHAR,
    vtkAbstractArray,
    vtkPoints,
    vtkStringArray,
)
from vtkmodules.vtkCommonDataModel import (
    VTK_VERTEX,
    vtkCellArray,
    vtkDataObject,
    vtkPolyData,
    vtkUnstructuredGrid,
)
from vtkmodules.vtkIOXML import vtkXMLWriter

from ._vtk_errors import VtkErrorCapture
from .atomic_files import write_then_replace
from .write_error import FrameWriteError, describe_error, errno_of

COMPRESSORS = ("lz4", "zlib", "none")


def check_compressor(compressor: str) -> None:
    """ValueError unless ``compressor`` is one of :data:`COMPRESSORS`."""
    if compressor not in COMPRESSORS:
        raise ValueError(f"compressor must be one of {COMPRESSORS}, got {compressor!r}")


def point_array(values: np.ndarray) -> np.ndarray:
    """Return ``values`` as a C-contiguous array of a dtype VTK can store (no copy if possible)."""
    array = np.asarray(values)
    if array.dtype == np.bool_:
        array = array.astype(np.uint8)
    elif array.dtype == np.float16:
        array = array.astype(np.float32)
    return np.ascontiguousarray(array)


def normalize_field_value(name: str, value: object) -> np.ndarray | list[str]:
    """Convert one field-data value to a numeric array (1-tuple for numbers) or a list of strings."""
    if isinstance(value, str):
        return [value]
    if isinstance(value, (bool, np.bool_)):
        return np.array([int(value)], dtype=np.uint8)
    if isinstance(value, numbers.Integral):
        return np.array([int(value)], dtype=np.int64)
    if isinstance(value, numbers.Real):
        return np.array([float(value)], dtype=np.float64)
    if isinstance(value, (np.ndarray, np.generic, list, tuple)):
        array = np.asarray(value)
        if array.ndim == 0:
            array = array.reshape(1)
        items = list(value) if isinstance(value, (list, tuple)) else array.reshape(-1).tolist()
        if array.ndim == 1 and items and all(isinstance(item, str) for item in items):
            return [str(item) for item in items]
        if array.dtype == np.bool_:
            array = array.astype(np.uint8)
        if array.dtype.kind not in "iuf" or array.ndim > 2:
            raise TypeError(
                f"field_data[{name!r}]: expected numbers, strings or a 1-D/2-D numeric array, "
                f"got dtype {array.dtype} with shape {array.shape}"
            )
        return np.ascontiguousarray(array)
    raise TypeError(
        f"field_data[{name!r}]: expected a number, a string or a small numeric array, "
        f"got {type(value).__name__}"
    )


def add_field_data(data_object: vtkDataObject, fields: Mapping[str, np.ndarray | list[str]],
                    keep_alive: list[object]) -> None:
    """Attach ``fields`` as field data (numeric arrays zero-copy, appended to ``keep_alive``; strings as vtkStringArray)."""
    field_data = data_object.GetFieldData()
    for name, value in fields.items():
        if isinstance(value, list):
            strings = vtkStringArray()
            strings.SetName(name)
            strings.SetNumberOfValues(len(value))
            for position, text in enumerate(value):
                strings.SetValue(position, text)
            field_data.AddArray(strings)
        else:
            keep_alive.append(value)
            vtk_array = numpy_to_vtk(value, deep=False)
            vtk_array.SetName(name)
            field_data.AddArray(vtk_array)


@dataclass
class VertexCells:
    """Cached VTK_VERTEX cell arrays for one particle count."""

    count: int
    cells: vtkCellArray
    types: vtkAbstractArray
    buffers: tuple[np.ndarray, ...]  # numpy memory the VTK arrays point into

    @classmethod
    def build(cls, count: int) -> VertexCells:
        offsets = np.arange(count + 1, dtype=np.int64)
        connectivity = np.arange(count, dtype=np.int64)
        types = np.full(count, VTK_VERTEX, dtype=np.uint8)
        cells = vtkCellArray()
        cells.SetData(numpy_to_vtk(offsets, deep=False, array_type=VTK_ID_TYPE),
                      numpy_to_vtk(connectivity, deep=False, array_type=VTK_ID_TYPE))
        vtk_types = numpy_to_vtk(types, deep=False, array_type=VTK_UNSIGNED_CHAR)
        return cls(count, cells, vtk_types, (offsets, connectivity, types))


def build_particle_grid(
    positions: np.ndarray,
    point_data: Mapping[str, np.ndarray],
    fields: Mapping[str, np.ndarray | list[str]],
    vertex_cells: VertexCells,
) -> tuple[vtkUnstructuredGrid, list[object]]:
    """Wrap the frame's numpy arrays (zero-copy) in a vtkUnstructuredGrid.

    Returns
    -------
    grid : vtkUnstructuredGrid
    keep_alive : list
        Objects the grid's arrays point into; keep them referenced until the
        grid has been written.
    """
    keep_alive: list[object] = [vertex_cells]
    points_np = np.ascontiguousarray(positions)
    keep_alive.append(points_np)
    points = vtkPoints()
    points.SetData(numpy_to_vtk(points_np, deep=False))
    grid = vtkUnstructuredGrid()
    grid.SetPoints(points)
    grid.SetCells(vertex_cells.types, vertex_cells.cells)
    grid_point_data = grid.GetPointData()
    for name, values in point_data.items():
        array = point_array(values)
        keep_alive.append(array)
        vtk_array = numpy_to_vtk(array, deep=False)
        vtk_array.SetName(str(name))
        grid_point_data.AddArray(vtk_array)
    add_field_data(grid, fields, keep_alive)
    return grid, keep_alive


def configure_writer(writer: vtkXMLWriter, compressor: str) -> None:
    """Appended raw data, UInt64 headers, Int64 ids and the given block compressor."""
    writer.SetDataModeToAppended()
    writer.EncodeAppendedDataOff()
    writer.SetHeaderTypeToUInt64()
    writer.SetIdTypeToInt64()
    if compressor == "lz4":
        writer.SetCompressorTypeToLZ4()
    elif compressor == "zlib":
        writer.SetCompressorTypeToZLib()
    else:
        writer.SetCompressorTypeToNone()


def write_vtk_xml(data: vtkDataObject, path: Path, writer: vtkXMLWriter, compressor: str) -> None:
    """Write ``data`` to ``path`` with ``writer`` (appended raw, UInt64 headers).

    Raises
    ------
    OSError
        With the system errno when VTK reports one (ENOSPC, EACCES, ...).
    """
    configure_writer(writer, compressor)
    writer.SetInputData(data)
    writer.SetFileName(str(path))
    capture = VtkErrorCapture(writer, writer.GetExecutive())
    if writer.Write() == 1 and writer.GetErrorCode() == 0 and not capture.messages:
        return
    code = writer.GetErrorCode()
    if 0 < code < 20000:  # below vtkErrorCode::UserError VTK stores errno values
        raise OSError(code, os.strerror(code), str(path))
    raise OSError(capture.summary() or f"VTK writer failed (error code {code})")


def build_triangle_mesh(points: np.ndarray, triangles: np.ndarray) -> tuple[vtkPolyData, list]:
    """Wrap checked points (m, 3) and int64 triangles (k, 3) (zero-copy) in a vtkPolyData; also the arrays to keep alive."""
    offsets = np.arange(0, 3 * len(triangles) + 1, 3, dtype=np.int64)
    connectivity = np.ascontiguousarray(triangles.reshape(-1))
    keep_alive: list[object] = [points, offsets, connectivity]
    vtk_points = vtkPoints()
    vtk_points.SetData(numpy_to_vtk(points, deep=False))
    polys = vtkCellArray()
    polys.SetData(numpy_to_vtk(offsets, deep=False, array_type=VTK_ID_TYPE),
                  numpy_to_vtk(connectivity, deep=False, array_type=VTK_ID_TYPE))
    poly = vtkPolyData()
    poly.SetPoints(vtk_points)
    poly.SetPolys(polys)
    return poly, keep_alive


def write_vtk_file(final_path: Path, build: Callable[[], tuple[vtkDataObject, list]], writer: Callable[[], vtkXMLWriter],
                   compressor: str, *, what: str, frame_index: int | None = None) -> None:
    """Build a VTK data object with ``build`` and write it atomically to ``final_path`` with a new ``writer()``.

    Raises
    ------
    FrameWriteError
        "cannot write {what} to {final_path}: cause" (one line); ``final_path`` is left as it was.
    """

    def write(tmp_path: Path) -> None:
        data, keep_alive = build()  # keep_alive: the numpy memory ``data`` points into, until written
        write_vtk_xml(data, tmp_path, writer(), compressor)

    try:
        write_then_replace(final_path, write)
    except BaseException as exc:
        raise FrameWriteError(
            f"cannot write {what} to {final_path}: {describe_error(exc)}",
            path=final_path, frame_index=frame_index, errno_code=errno_of(exc),
        ) from exc
