"""Write simulation frames as a ``.vtu`` time series on a background thread.

Each frame becomes ``{series_name}_{index:06d}.vtu``: a vtkUnstructuredGrid with
one VTK_VERTEX cell per particle, written by VTK's XML writer in appended raw
binary mode with UInt64 headers, from zero-copy numpy arrays. After every frame
the ``{series_name}.pvd`` index is rewritten atomically. See
``research/vtk_output_formats.md`` for the measurements behind these choices.

The frame record is duck-typed (``index``, ``time``, ``step``, ``positions``,
``point_data``, ``field_data``); this module imports neither ``solver`` nor Warp.
"""

from __future__ import annotations

import math
import numbers
import os
import queue
import threading
import warnings
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Protocol, Sequence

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
from vtkmodules.vtkIOXML import (
    vtkXMLPolyDataWriter,
    vtkXMLUnstructuredGridWriter,
    vtkXMLWriter,
)

from ._vtk_errors import VtkErrorCapture
from .series import (
    SeriesEntry,
    frame_file_name,
    frame_index_from_name,
    read_pvd,
    remove_quietly,
    temporary_path,
    write_pvd,
)

COMPRESSORS = ("lz4", "zlib", "none")


class FrameWriteError(OSError):
    """Output could not be written; the message is one line naming file and cause.

    Attributes
    ----------
    path : str or None
        The file (or folder) that could not be written.
    frame_index : int or None
        The frame being written, if any.
    errno : int or None
        The OS error number of the cause, when there is one (e.g. ENOSPC).
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | os.PathLike | None = None,
        frame_index: int | None = None,
        errno_code: int | None = None,
    ) -> None:
        super().__init__(message)
        self.errno = errno_code  # setting errno alone keeps str(self) == message
        self.path = None if path is None else str(path)
        self.frame_index = frame_index

    def copy(self) -> FrameWriteError:
        """Return a fresh exception with the same message, attributes and cause."""
        twin = FrameWriteError(
            str(self), path=self.path, frame_index=self.frame_index, errno_code=self.errno
        )
        twin.__cause__ = self.__cause__
        return twin


class FrameLike(Protocol):
    """What :meth:`FrameWriter.write` needs from a frame (see ``turbsph.solver.frame.Frame``)."""

    index: int
    time: float
    step: int
    positions: np.ndarray
    point_data: Mapping[str, np.ndarray]
    field_data: Mapping[str, object]


def describe_error(exc: BaseException) -> str:
    """Return a one-line description of ``exc`` (``strerror`` for OS errors)."""
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    else:
        text = str(exc) or type(exc).__name__
        if not isinstance(exc, OSError):
            text = f"{type(exc).__name__}: {text}"
    return " ".join(text.split())


def _errno_of(exc: BaseException) -> int | None:
    return exc.errno if isinstance(exc, OSError) else None


# --------------------------------------------------------------------------- #
# numpy -> VTK conversion
# --------------------------------------------------------------------------- #


def _point_array(values: np.ndarray) -> np.ndarray:
    """Return ``values`` as a C-contiguous array of a dtype VTK can store (no copy if possible)."""
    array = np.asarray(values)
    if array.dtype == np.bool_:
        array = array.astype(np.uint8)
    elif array.dtype == np.float16:
        array = array.astype(np.float32)
    return np.ascontiguousarray(array)


def _normalize_field_value(name: str, value: object) -> np.ndarray | list[str]:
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


def normalize_field_data(frame: FrameLike) -> dict[str, np.ndarray | list[str]]:
    """Return the frame's field data plus ``time`` and ``step`` as arrays or string lists."""
    fields = {str(name): _normalize_field_value(str(name), value)
              for name, value in dict(frame.field_data).items()}
    fields["time"] = np.array([float(frame.time)], dtype=np.float64)
    fields["step"] = np.array([int(frame.step)], dtype=np.int64)
    return fields


def _add_field_data(data_object: vtkDataObject, fields: Mapping[str, np.ndarray | list[str]],
                    keep_alive: list[object]) -> None:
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
class _VertexCells:
    """Cached VTK_VERTEX cell arrays for one particle count."""

    count: int
    cells: vtkCellArray
    types: vtkAbstractArray
    buffers: tuple[np.ndarray, ...]  # numpy memory the VTK arrays point into

    @classmethod
    def build(cls, count: int) -> _VertexCells:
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
    vertex_cells: _VertexCells,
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
        array = _point_array(values)
        keep_alive.append(array)
        vtk_array = numpy_to_vtk(array, deep=False)
        vtk_array.SetName(str(name))
        grid_point_data.AddArray(vtk_array)
    _add_field_data(grid, fields, keep_alive)
    return grid, keep_alive


def _configure_writer(writer: vtkXMLWriter, compressor: str) -> None:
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
    _configure_writer(writer, compressor)
    writer.SetInputData(data)
    writer.SetFileName(str(path))
    capture = VtkErrorCapture(writer, writer.GetExecutive())
    if writer.Write() == 1 and writer.GetErrorCode() == 0 and not capture.messages:
        return
    code = writer.GetErrorCode()
    if 0 < code < 20000:  # below vtkErrorCode::UserError VTK stores errno values
        raise OSError(code, os.strerror(code), str(path))
    raise OSError(capture.summary() or f"VTK writer failed (error code {code})")


# --------------------------------------------------------------------------- #
# output folder checks
# --------------------------------------------------------------------------- #


def ensure_writable_dir(out_dir: str | os.PathLike) -> Path:
    """Create ``out_dir`` if needed and check that files can be created in it.

    Raises
    ------
    FrameWriteError
        With a one-line message naming the folder and the cause.
    """
    folder = Path(out_dir).expanduser().absolute()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        if not folder.is_dir():
            raise NotADirectoryError(20, "Not a directory", str(folder))
        probe = folder / f".write_probe.{os.getpid()}.{threading.get_ident()}.tmp"
        try:
            with open(probe, "wb") as stream:
                stream.write(b"probe")
        finally:
            remove_quietly(probe)
    except OSError as exc:
        raise FrameWriteError(
            f"cannot write to output folder {folder}: {describe_error(exc)}",
            path=folder, errno_code=_errno_of(exc),
        ) from exc
    return folder


def _check_file_stem(kind: str, name: str) -> str:
    if not name or name in (".", "..") or "/" in name or os.sep in name or "\0" in name:
        raise ValueError(f"{kind} {name!r} must be a plain file name without folders")
    return name


# --------------------------------------------------------------------------- #
# the background writer
# --------------------------------------------------------------------------- #


@dataclass
class _Job:
    """One frame waiting in the queue, already validated."""

    index: int
    time: float
    positions: np.ndarray
    point_data: dict[str, np.ndarray]
    fields: dict[str, np.ndarray | list[str]]


class _SeriesWorker:
    """State shared by a :class:`FrameWriter` and its thread (holds no reference to the writer)."""

    def __init__(self, folder: Path, series_name: str, compressor: str, queue_depth: int,
                 fsync_index: bool, entries: dict[int, SeriesEntry]) -> None:
        self.folder = folder
        self.series_name = series_name
        self.pvd_path = folder / f"{series_name}.pvd"
        self.compressor = compressor
        self.fsync_index = fsync_index
        self.entries = entries
        self.lock = threading.Lock()
        self.error: FrameWriteError | None = None
        self.error_reported = False
        self.frames_written = 0
        self.jobs: queue.Queue[Any] = queue.Queue(maxsize=queue_depth)  # _Job, a pending frame, or None (stop)
        self.vertex_cells: _VertexCells | None = None
        self.stopped = False
        self.thread = threading.Thread(
            target=self.run, name=f"FrameWriter[{folder / series_name}]", daemon=True
        )

    # ---- thread side ---------------------------------------------------- #

    def run(self) -> None:
        while True:
            job = self.jobs.get()
            try:
                if job is None:
                    return
                if self.error is None:
                    try:
                        if not isinstance(job, _Job):  # a pending frame: its arrays arrive here, off the caller's thread
                            job = _validate_frame(job.result())
                        self.write_job(job)
                    except FrameWriteError as exc:
                        self.error = exc
                    except BaseException as exc:  # noqa: BLE001 - must never kill the thread
                        self.error = FrameWriteError(
                            f"cannot write frame {job.index}: {describe_error(exc)}",
                            frame_index=job.index, errno_code=_errno_of(exc),
                        )
                        self.error.__cause__ = exc
                elif not isinstance(job, _Job):
                    # nothing more is written, but a pending frame is still resolved: it may hold a
                    # staging buffer that its producer waits to reuse
                    try:
                        job.result()
                    except BaseException:  # noqa: BLE001 - already failing; the first error is the one reported
                        pass
            finally:
                self.jobs.task_done()

    def write_job(self, job: _Job) -> None:
        file_name = frame_file_name(self.series_name, job.index)
        final_path = self.folder / file_name
        tmp_path = temporary_path(final_path)
        try:
            count = job.positions.shape[0]
            if self.vertex_cells is None or self.vertex_cells.count != count:
                self.vertex_cells = _VertexCells.build(count)
            grid, keep_alive = build_particle_grid(
                job.positions, job.point_data, job.fields, self.vertex_cells
            )
            write_vtk_xml(grid, tmp_path, vtkXMLUnstructuredGridWriter(), self.compressor)
            del grid, keep_alive
            os.replace(tmp_path, final_path)
        except BaseException as exc:
            remove_quietly(tmp_path)
            raise FrameWriteError(
                f"cannot write frame {job.index} to {final_path}: {describe_error(exc)}",
                path=final_path, frame_index=job.index, errno_code=_errno_of(exc),
            ) from exc
        with self.lock:
            new_entries = dict(self.entries)
        new_entries[job.index] = SeriesEntry(job.time, file_name)
        try:
            write_pvd(self.pvd_path, sorted_entries(new_entries), fsync=self.fsync_index)
        except BaseException as exc:
            raise FrameWriteError(
                f"cannot update series index {self.pvd_path} after frame {job.index}: "
                f"{describe_error(exc)}",
                path=self.pvd_path, frame_index=job.index, errno_code=_errno_of(exc),
            ) from exc
        with self.lock:
            self.entries = new_entries
            self.frames_written += 1

    # ---- caller side ---------------------------------------------------- #

    def raise_pending(self, *, again: bool) -> None:
        """Raise the stored error; if ``again`` is False, only if not raised before."""
        error = self.error
        if error is not None and (again or not self.error_reported):
            self.error_reported = True
            raise error.copy()

    def stop(self) -> None:
        """Let the queue drain, then end the thread (idempotent)."""
        if not self.stopped:
            self.stopped = True
            if self.thread.is_alive():
                self.jobs.put(None)
                self.thread.join()

    def stop_unclosed(self) -> None:
        """Finalizer for a writer dropped without close(): drain, and warn about errors."""
        self.stop()
        if self.error is not None and not self.error_reported:
            self.error_reported = True
            warnings.warn(f"FrameWriter was not closed and failed: {self.error}",
                          RuntimeWarning, stacklevel=1)


def sorted_entries(entries: Mapping[int, SeriesEntry]) -> list[SeriesEntry]:
    """Return the entries ordered by frame index."""
    return [entries[index] for index in sorted(entries)]


class FrameWriter:
    """Write frames to ``{out_dir}/{series_name}_{index:06d}.vtu`` plus a ``.pvd`` index.

    Writing happens on a background thread behind a bounded queue: :meth:`write`
    only blocks when the thread is ``queue_depth`` frames behind. The frame's
    arrays are used without copying, so they must not be modified after
    :meth:`write` until :meth:`flush` or :meth:`close` returns.

    Parameters
    ----------
    out_dir : path-like
        Output folder, created if needed.
    series_name : str
        Prefix of the frame files and name of the ``.pvd``.
    compressor : {"lz4", "zlib", "none"}
        Compression of the appended raw data blocks.
    queue_depth : int
        Number of frames that may wait for the writer thread (>= 1).
    append_from : int or None
        Continue an existing series: keep the entries of ``{series_name}.pvd``
        whose frame index is below ``append_from`` and drop the rest from the
        index (their files are replaced when those frames are written again).
        None starts a new series with an empty index.
    fsync_index : bool
        fsync each new ``.pvd`` before it replaces the old one (it is small).
        Frame files themselves are not fsynced.

    Raises
    ------
    FrameWriteError
        If ``out_dir`` cannot be created or written, or the index cannot be written.
    ValueError
        For a bad compressor, queue depth or series name, or if ``append_from``
        is given but the ``.pvd`` is missing or was not written by this naming scheme.

    Examples
    --------
    >>> with FrameWriter("out/run1") as writer:       # doctest: +SKIP
    ...     for frame in simulation.frames():
    ...         writer.write(frame)
    """

    def __init__(
        self,
        out_dir: str | os.PathLike,
        *,
        series_name: str = "particles",
        compressor: str = "lz4",
        queue_depth: int = 2,
        append_from: int | None = None,
        fsync_index: bool = True,
    ) -> None:
        if compressor not in COMPRESSORS:
            raise ValueError(f"compressor must be one of {COMPRESSORS}, got {compressor!r}")
        if int(queue_depth) < 1:
            raise ValueError(f"queue_depth must be >= 1, got {queue_depth}")
        _check_file_stem("series_name", series_name)
        folder = ensure_writable_dir(out_dir)
        pvd_path = folder / f"{series_name}.pvd"
        entries = {} if append_from is None else _entries_to_keep(pvd_path, series_name,
                                                                   int(append_from))
        try:
            write_pvd(pvd_path, sorted_entries(entries), fsync=fsync_index)
        except OSError as exc:
            raise FrameWriteError(
                f"cannot write series index {pvd_path}: {describe_error(exc)}",
                path=pvd_path, errno_code=exc.errno,
            ) from exc
        self._worker = _SeriesWorker(folder, series_name, compressor, int(queue_depth),
                                     fsync_index, entries)
        self._closed = False
        self._worker.thread.start()
        self._finalizer = weakref.finalize(self, self._worker.stop_unclosed)

    # ---- properties ------------------------------------------------------ #

    @property
    def out_dir(self) -> Path:
        """The output folder (absolute)."""
        return self._worker.folder

    @property
    def series_name(self) -> str:
        """Prefix of the frame files."""
        return self._worker.series_name

    @property
    def pvd_path(self) -> Path:
        """Path of the ``.pvd`` index."""
        return self._worker.pvd_path

    @property
    def frames_written(self) -> int:
        """Number of frames this writer has fully written (file and index entry)."""
        with self._worker.lock:
            return self._worker.frames_written

    @property
    def entries(self) -> list[SeriesEntry]:
        """The ``(time, file)`` entries the ``.pvd`` lists now, by frame index."""
        with self._worker.lock:
            return sorted_entries(self._worker.entries)

    @property
    def error(self) -> FrameWriteError | None:
        """The first error of the writer thread, or None."""
        return self._worker.error

    # ---- writing --------------------------------------------------------- #

    def write(self, frame: FrameLike) -> None:
        """Queue ``frame`` for writing; block only while the queue is full.

        ``frame`` is a :class:`FrameLike`, or a pending frame: an object whose ``result()`` returns one
        (``turbsph.solver.frame.PendingFrame``, whose arrays are still being copied from the GPU). A pending frame is
        resolved and validated on the writer thread, and whatever its ``result()`` raises becomes the
        writer's :class:`FrameWriteError` (with that exception as its ``__cause__``).

        Raises
        ------
        FrameWriteError
            If an earlier frame failed to write (then nothing more is written).
        ValueError, TypeError
            If the frame is malformed (checked here, before queueing).
        RuntimeError
            After :meth:`close`.
        """
        if self._closed:
            raise RuntimeError("FrameWriter.write() called after close()")
        self._worker.raise_pending(again=True)
        if callable(getattr(frame, "result", None)):
            self._worker.jobs.put(frame)  # resolved and validated on the writer thread
        else:
            self._worker.jobs.put(_validate_frame(frame))

    def flush(self) -> None:
        """Block until every queued frame is written; raise a pending error."""
        if not self._closed:
            self._worker.jobs.join()
        self._worker.raise_pending(again=True)

    def close(self) -> None:
        """Write the queued frames, stop the thread, and raise an error not yet raised.

        Safe to call more than once.
        """
        self._closed = True
        self._worker.stop()
        self._finalizer.detach()
        self._worker.raise_pending(again=False)

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, traceback: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"FrameWriter({str(self.out_dir)!r}, series_name={self.series_name!r}, "
                f"compressor={self._worker.compressor!r}, frames_written={self.frames_written})")


def _entries_to_keep(pvd_path: Path, series_name: str, append_from: int) -> dict[int, SeriesEntry]:
    """Entries of an existing ``.pvd`` with frame index < ``append_from``."""
    if append_from < 0:
        raise ValueError(f"append_from must be >= 0, got {append_from}")
    if not pvd_path.exists():
        if append_from == 0:
            return {}
        raise ValueError(f"cannot continue series from frame {append_from}: {pvd_path} not found")
    kept: dict[int, SeriesEntry] = {}
    for entry in read_pvd(pvd_path):
        index = frame_index_from_name(series_name, entry.file)
        if index is None:
            raise ValueError(
                f"cannot continue series {pvd_path}: entry {entry.file!r} does not follow "
                f"the {frame_file_name(series_name, 0).replace('000000', 'NNNNNN')} naming"
            )
        if index < append_from:
            kept[index] = entry
    return kept


def _validate_frame(frame: FrameLike) -> _Job:
    """Check shapes and types on the caller's thread and build the queue record."""
    index = int(frame.index)
    if index < 0:
        raise ValueError(f"frame index must be >= 0, got {index}")
    time = float(frame.time)
    if not math.isfinite(time):
        raise ValueError(f"frame {index}: time must be finite, got {time}")
    positions = np.asarray(frame.positions)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"frame {index}: positions must have shape (n, 3), got {positions.shape}")
    if positions.dtype not in (np.float32, np.float64):
        raise ValueError(f"frame {index}: positions must be float32 or float64, got {positions.dtype}")
    count = positions.shape[0]
    point_data: dict[str, np.ndarray] = {}
    for name, values in dict(frame.point_data).items():
        array = np.asarray(values)
        if array.ndim not in (1, 2) or array.shape[0] != count:
            raise ValueError(
                f"frame {index}: point_data[{name!r}] must have {count} rows (1-D or 2-D), "
                f"got shape {array.shape}"
            )
        if array.dtype.kind not in "biuf":
            raise ValueError(f"frame {index}: point_data[{name!r}] has unsupported dtype {array.dtype}")
        point_data[str(name)] = array
    return _Job(index, time, positions, point_data, normalize_field_data(frame))


# --------------------------------------------------------------------------- #
# static obstacles
# --------------------------------------------------------------------------- #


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
    if compressor not in COMPRESSORS:
        raise ValueError(f"compressor must be one of {COMPRESSORS}, got {compressor!r}")
    checked = [_check_mesh(name, points, triangles) for name, points, triangles in meshes]
    folder = ensure_writable_dir(out_dir)
    written: list[Path] = []
    for name, points, triangles in checked:
        final_path = folder / f"{name}.vtp"
        tmp_path = temporary_path(final_path)
        try:
            poly, keep_alive = _build_triangle_mesh(points, triangles)
            write_vtk_xml(poly, tmp_path, vtkXMLPolyDataWriter(), compressor)
            del poly, keep_alive
            os.replace(tmp_path, final_path)
        except BaseException as exc:
            remove_quietly(tmp_path)
            raise FrameWriteError(
                f"cannot write obstacle {name!r} to {final_path}: {describe_error(exc)}",
                path=final_path, errno_code=_errno_of(exc),
            ) from exc
        written.append(final_path)
    return written


def _check_mesh(name: str, points: Sequence | np.ndarray,
                triangles: Sequence | np.ndarray) -> tuple[str, np.ndarray, np.ndarray]:
    _check_file_stem("obstacle name", str(name))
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


def _build_triangle_mesh(points: np.ndarray, triangles: np.ndarray) -> tuple[vtkPolyData, list]:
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
