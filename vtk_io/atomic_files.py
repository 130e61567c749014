"""Durable file writing: a file appears complete or not at all, and output folders are checked first.

Every file is written under a hidden temporary name in its own folder and moved into place with
``os.replace``, so a viewer (or a crash) never sees half a file.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Callable

from .write_error import FrameWriteError, describe_error, errno_of


def temporary_path(final_path: Path) -> Path:
    """Return the temporary name used while ``final_path`` is being written.

    The name is hidden, lives in the same folder (so ``os.replace`` is atomic)
    and contains the process id, so two processes never share one.
    """
    return final_path.with_name(f".{final_path.name}.{os.getpid()}.tmp")


def remove_quietly(path: Path) -> None:
    """Delete ``path`` if it exists (not following symlinks), ignoring errors."""
    try:
        os.unlink(path)
    except OSError:
        pass


def write_then_replace(final_path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write`` on the temporary name of ``final_path``, then move that file into place.

    Raises
    ------
    BaseException
        Whatever ``write`` or the rename raises; the temporary file is removed
        and ``final_path`` is left as it was.
    """
    tmp_path = temporary_path(final_path)
    try:
        write(tmp_path)
        os.replace(tmp_path, final_path)
    except BaseException:
        remove_quietly(tmp_path)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, then ``os.replace``).

    Parameters
    ----------
    path : path-like
        Destination file.
    data : bytes
        Complete new content.
    fsync : bool
        Flush the temporary file to disk before the rename, so that after a
        crash ``path`` holds either the old or the new content, never nothing.

    Raises
    ------
    OSError
        If any step fails; the temporary file is removed and ``path`` is
        left as it was.
    """

    def write(tmp_path: Path) -> None:
        with open(tmp_path, "wb") as stream:
            stream.write(data)
            stream.flush()
            if fsync:
                os.fsync(stream.fileno())

    write_then_replace(Path(path), write)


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
            path=folder, errno_code=errno_of(exc),
        ) from exc
    return folder


def check_file_stem(kind: str, name: str) -> str:
    """``name`` if it can be a file name in the output folder (no folders in it); else ValueError naming ``kind``."""
    if not name or name in (".", "..") or "/" in name or os.sep in name or "\0" in name:
        raise ValueError(f"{kind} {name!r} must be a plain file name without folders")
    return name
