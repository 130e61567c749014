"""The one error of VTK output (:class:`FrameWriteError`) and the one-line causes it quotes."""

from __future__ import annotations

import os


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


def describe_error(exc: BaseException) -> str:
    """Return a one-line description of ``exc`` (``strerror`` for OS errors)."""
    if isinstance(exc, OSError) and exc.strerror:
        text = exc.strerror
    else:
        text = str(exc) or type(exc).__name__
        if not isinstance(exc, OSError):
            text = f"{type(exc).__name__}: {text}"
    return " ".join(text.split())


def errno_of(exc: BaseException) -> int | None:
    """The OS error number of ``exc`` (None for other exceptions)."""
    return exc.errno if isinstance(exc, OSError) else None
