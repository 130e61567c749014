"""Read a frame series written by :class:`vtk_io.FrameWriter` (read-only)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Sequence

import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import vtkStringArray
from vtkmodules.vtkCommonDataModel import vtkUnstructuredGrid
from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader

from ._vtk_errors import VtkErrorCapture
from .series import read_pvd

if TYPE_CHECKING:  # pyvista is only needed to wrap frames; writing a run must not need it
    import pyvista

FieldValue = float | int | str | np.ndarray | list[str]


def read_vtu(path: str | os.PathLike) -> vtkUnstructuredGrid:
    """Read one ``.vtu`` with vtkXMLUnstructuredGridReader.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If VTK cannot parse the file.
    """
    file_path = Path(path)
    if not file_path.is_file():
        raise FileNotFoundError(2, "No such file", str(file_path))
    reader = vtkXMLUnstructuredGridReader()
    capture = VtkErrorCapture(reader, reader.GetExecutive())
    reader.SetFileName(str(file_path))
    reader.Update()
    if capture.messages or reader.GetErrorCode() != 0:
        raise ValueError(f"cannot read {file_path}: {capture.summary() or 'VTK reader failed'}")
    grid = vtkUnstructuredGrid()
    grid.ShallowCopy(reader.GetOutput())
    return grid


def grid_arrays(grid: vtkUnstructuredGrid) -> dict[str, np.ndarray]:
    """Return ``{"points": (n, 3), name: array, ...}`` for a grid's points and point data."""
    arrays = {"points": vtk_to_numpy(grid.GetPoints().GetData())}
    point_data = grid.GetPointData()
    for position in range(point_data.GetNumberOfArrays()):
        vtk_array = point_data.GetAbstractArray(position)
        arrays[vtk_array.GetName()] = vtk_to_numpy(vtk_array)
    return arrays


def grid_field_data(grid: vtkUnstructuredGrid) -> dict[str, FieldValue]:
    """Return a grid's field data; 1-value arrays come back as Python scalars or strings."""
    fields: dict[str, FieldValue] = {}
    field_data = grid.GetFieldData()
    for position in range(field_data.GetNumberOfArrays()):
        vtk_array = field_data.GetAbstractArray(position)
        name = vtk_array.GetName()
        if isinstance(vtk_array, vtkStringArray):
            values = [vtk_array.GetValue(k) for k in range(vtk_array.GetNumberOfValues())]
            fields[name] = values[0] if len(values) == 1 else values
            continue
        array = vtk_to_numpy(vtk_array)
        fields[name] = array.reshape(-1)[0].item() if array.size == 1 else array
    return fields


class Series:
    """A time series of particle frames, read lazily file by file.

    Parameters
    ----------
    times : sequence of float
        Simulated time of each frame.
    files : sequence of path-like
        The ``.vtu`` file of each frame.
    source : path-like or None
        Where the series was read from (``.pvd`` or ``.vtu``).

    Notes
    -----
    Every call of :meth:`frame`, :meth:`arrays` or :meth:`field_data` reads the
    file again; nothing is cached and nothing is ever written.
    """

    def __init__(self, times: Sequence[float] | np.ndarray, files: Sequence[str | os.PathLike],
                 source: str | os.PathLike | None = None) -> None:
        self.times = np.asarray(times, dtype=np.float64).copy()
        self.times.flags.writeable = False
        self.files = [Path(file) for file in files]
        if len(self.files) != len(self.times):
            raise ValueError(f"{len(self.times)} times but {len(self.files)} files")
        self.source = None if source is None else Path(source)

    def __len__(self) -> int:
        return len(self.files)

    def __iter__(self) -> Iterator["pyvista.UnstructuredGrid"]:
        for position in range(len(self)):
            yield self.frame(position)

    def __getitem__(self, i: int) -> "pyvista.UnstructuredGrid":
        return self.frame(i)

    def __repr__(self) -> str:
        span = f", t=[{float(self.times[0])!r}, {float(self.times[-1])!r}]" if len(self) else ""
        return f"Series({str(self.source)!r}, {len(self)} frames{span})"

    def _file(self, i: int) -> Path:
        return self.files[i]  # IndexError for a bad index; negative indices allowed

    def vtk_frame(self, i: int) -> vtkUnstructuredGrid:
        """Read frame ``i`` as a plain vtkUnstructuredGrid."""
        return read_vtu(self._file(i))

    def frame(self, i: int) -> "pyvista.UnstructuredGrid":
        """Read frame ``i`` (negative indices count from the end) as a pyvista grid."""
        import pyvista

        return pyvista.wrap(self.vtk_frame(i))

    def arrays(self, i: int) -> dict[str, np.ndarray]:
        """Read frame ``i`` and return ``{"points": (n, 3), point-data name: array}``."""
        return grid_arrays(self.vtk_frame(i))

    def field_data(self, i: int) -> dict[str, FieldValue]:
        """Read frame ``i`` and return its field data (``time``, ``step``, ...)."""
        return grid_field_data(self.vtk_frame(i))


def read_series(path: str | os.PathLike) -> Series:
    """Open a series from a ``.pvd``, a folder holding one ``.pvd``, or a single ``.vtu``.

    Parameters
    ----------
    path : path-like
        A ``.pvd`` file; a folder containing exactly one ``.pvd``; or a ``.vtu``
        file (a one-frame series whose time is its ``time`` field, else 0).

    Returns
    -------
    Series

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist, or a folder has no ``.pvd``.
    ValueError
        If a folder has several ``.pvd`` files or the file type is not supported.
    """
    source = Path(path)
    if source.is_dir():
        candidates = sorted(source.glob("*.pvd"))
        if not candidates:
            raise FileNotFoundError(2, "No .pvd series file in folder", str(source))
        if len(candidates) > 1:
            # a run folder: the particle series, not the instant-kernel or surface series beside it
            main = [c for c in candidates if not c.stem.endswith(("_kernels", "_surface"))]
            if len(main) == 1:
                candidates = main
        if len(candidates) > 1:
            names = ", ".join(candidate.name for candidate in candidates)
            raise ValueError(f"{source} holds several series ({names}); pass the .pvd to read")
        source = candidates[0]
    if not source.exists():
        raise FileNotFoundError(2, "No such file or directory", str(source))
    suffix = source.suffix.lower()
    if suffix == ".pvd":
        entries = read_pvd(source)
        files = [Path(entry.file) if Path(entry.file).is_absolute() else source.parent / entry.file
                 for entry in entries]
        return Series([entry.time for entry in entries], files, source)
    if suffix == ".vtu":
        time = grid_field_data(read_vtu(source)).get("time", 0.0)
        return Series([float(time) if np.isscalar(time) else 0.0], [source], source)
    raise ValueError(f"{source}: expected a .pvd, a .vtu or a folder")
