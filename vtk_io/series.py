"""ParaView ``.pvd`` collection files: naming, atomic writing, parsing and continuing a series.

A ``.pvd`` lists one ``<DataSet timestep="..." file="..."/>`` per frame. It is
rewritten after every frame through a temporary file in the same folder and
``os.replace``, so a viewer that reloads it mid-run never sees a partial index.
"""

from __future__ import annotations

import os
import re
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import Iterable, Mapping, NamedTuple
from xml.sax.saxutils import quoteattr

from .atomic_files import atomic_write_bytes


class SeriesEntry(NamedTuple):
    """One frame listed in a ``.pvd``.

    Attributes
    ----------
    time : float
        Simulated time of the frame, written with full double precision.
    file : str
        Path of the frame file as written in the ``.pvd`` (relative to its
        folder for files written by :class:`vtk_io.FrameWriter`).
    """

    time: float
    file: str


def frame_file_name(series_name: str, index: int) -> str:
    """Return the file name of frame ``index``: ``{series_name}_{index:06d}.vtu``."""
    return f"{series_name}_{int(index):06d}.vtu"


def frame_index_from_name(series_name: str, file_name: str) -> int | None:
    """Return the frame index encoded in ``file_name``, or None if it does not match.

    Parameters
    ----------
    series_name : str
        Series prefix, e.g. ``"particles"``.
    file_name : str
        A file name or path; only its last component is examined.
    """
    match = re.fullmatch(re.escape(series_name) + r"_(\d+)\.vtu", Path(file_name).name)
    return int(match.group(1)) if match else None


def pvd_text(entries: Iterable[SeriesEntry]) -> str:
    """Return the XML text of a ``.pvd`` listing ``entries`` in the given order.

    Times are written with ``repr(float(t))``, the shortest string that reads
    back as the same double.
    """
    byte_order = "LittleEndian" if sys.byteorder == "little" else "BigEndian"
    lines = [
        '<?xml version="1.0"?>',
        f'<VTKFile type="Collection" version="1.0" byte_order="{byte_order}" header_type="UInt64">',
        "  <Collection>",
    ]
    for entry in entries:
        lines.append(
            f'    <DataSet timestep="{float(entry.time)!r}" group="" part="0" '
            f"file={quoteattr(str(entry.file))}/>"
        )
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def write_pvd(path: str | os.PathLike, entries: Iterable[SeriesEntry], *, fsync: bool = True) -> None:
    """Atomically (re)write the ``.pvd`` at ``path`` listing ``entries``.

    Raises
    ------
    OSError
        If the file cannot be written; the previous ``.pvd`` is left intact.
    """
    atomic_write_bytes(path, pvd_text(entries).encode("utf-8"), fsync=fsync)


def read_pvd(path: str | os.PathLike) -> list[SeriesEntry]:
    """Parse a ``.pvd`` and return its entries in file order.

    Parameters
    ----------
    path : path-like
        The ``.pvd`` file. It is only read.

    Returns
    -------
    list of SeriesEntry
        ``(time, file)`` per ``DataSet``; ``file`` exactly as written in the
        ``.pvd``. A missing ``timestep`` attribute gives the entry's position.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not a VTK ``Collection`` or an entry is malformed.
    """
    pvd_path = Path(path)
    try:
        root = ElementTree.parse(pvd_path).getroot()
    except ElementTree.ParseError as exc:
        raise ValueError(f"{pvd_path} is not valid XML: {exc}") from exc
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        raise ValueError(f"{pvd_path} is not a VTK Collection (.pvd) file")
    entries: list[SeriesEntry] = []
    for position, element in enumerate(root.iter("DataSet")):
        file_name = element.get("file")
        if not file_name:
            raise ValueError(f"{pvd_path}: DataSet #{position} has no file attribute")
        try:
            time = float(element.get("timestep", position))
        except ValueError as exc:
            raise ValueError(
                f"{pvd_path}: DataSet #{position} has a bad timestep {element.get('timestep')!r}"
            ) from exc
        entries.append(SeriesEntry(time, file_name))
    return entries


def sorted_entries(entries: Mapping[int, SeriesEntry]) -> list[SeriesEntry]:
    """Return the entries ordered by frame index."""
    return [entries[index] for index in sorted(entries)]


def entries_to_keep(pvd_path: Path, series_name: str, append_from: int) -> dict[int, SeriesEntry]:
    """Entries of an existing ``.pvd`` with frame index < ``append_from`` (a series continued from that frame)."""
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
