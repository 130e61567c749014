"""Write simulation frames as a ``.vtu`` time series on a background thread.

Each frame becomes ``{series_name}_{index:06d}.vtu`` (encoded by :mod:`.encode`, written
atomically by :mod:`.atomic_files`); after every frame the ``{series_name}.pvd`` index
(:mod:`.series`) is rewritten atomically.

The frame record is duck-typed (``index``, ``time``, ``step``, ``positions``,
``point_data``, ``field_data``); this module imports neither ``solver`` nor Warp.
"""

from __future__ import annotations

import math
import os
import queue
import threading
import warnings
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Protocol

import numpy as np
from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridWriter

from .atomic_files import check_file_stem, ensure_writable_dir
from .encode import VertexCells, build_particle_grid, check_compressor, normalize_field_value, write_vtk_file
from .series import SeriesEntry, entries_to_keep, frame_file_name, sorted_entries, write_pvd
from .write_error import FrameWriteError, describe_error, errno_of


class FrameLike(Protocol):
    """What :meth:`FrameWriter.write` needs from a frame (see ``turbsph.solver.frame.Frame``)."""

    index: int
    time: float
    step: int
    positions: np.ndarray
    point_data: Mapping[str, np.ndarray]
    field_data: Mapping[str, object]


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
        self.vertex_cells: VertexCells | None = None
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
                            frame_index=job.index, errno_code=errno_of(exc),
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

        def build():
            count = job.positions.shape[0]
            if self.vertex_cells is None or self.vertex_cells.count != count:
                self.vertex_cells = VertexCells.build(count)
            return build_particle_grid(job.positions, job.point_data, job.fields, self.vertex_cells)

        write_vtk_file(self.folder / file_name, build, vtkXMLUnstructuredGridWriter, self.compressor,
                       what=f"frame {job.index}", frame_index=job.index)
        with self.lock:
            new_entries = dict(self.entries)
        new_entries[job.index] = SeriesEntry(job.time, file_name)
        try:
            write_pvd(self.pvd_path, sorted_entries(new_entries), fsync=self.fsync_index)
        except BaseException as exc:
            raise FrameWriteError(
                f"cannot update series index {self.pvd_path} after frame {job.index}: "
                f"{describe_error(exc)}",
                path=self.pvd_path, frame_index=job.index, errno_code=errno_of(exc),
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
        check_compressor(compressor)
        if int(queue_depth) < 1:
            raise ValueError(f"queue_depth must be >= 1, got {queue_depth}")
        check_file_stem("series_name", series_name)
        folder = ensure_writable_dir(out_dir)
        pvd_path = folder / f"{series_name}.pvd"
        entries = {} if append_from is None else entries_to_keep(pvd_path, series_name, int(append_from))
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


def normalize_field_data(frame: FrameLike) -> dict[str, np.ndarray | list[str]]:
    """Return the frame's field data plus ``time`` and ``step`` as arrays or string lists."""
    fields = {str(name): normalize_field_value(str(name), value)
              for name, value in dict(frame.field_data).items()}
    fields["time"] = np.array([float(frame.time)], dtype=np.float64)
    fields["step"] = np.array([int(frame.step)], dtype=np.int64)
    return fields
