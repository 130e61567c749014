"""SIGINT and SIGTERM during ``turbsph run``: finish the frame in progress, or stop at once."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Optional

from turbsph.pipelines.errors import EXIT_INTERRUPTED, EXIT_TERMINATED


class StopSignals:
    """SIGINT and SIGTERM during a run (a context manager).

    Inside :meth:`finishing_frames` the first signal only asks the frame loop to
    stop after the frame in progress (``requested`` holds its number), so every
    frame started is written and a checkpoint taken; a second signal, or one
    outside it (building the scene, compiling kernels), raises :class:`RunStopped`
    at once. Handlers are installed in the main thread only and restored on exit.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.requested: Optional[int] = None
        self._graceful = False
        self._saved: dict = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self._saved[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc):
        for signum, handler in self._saved.items():
            signal.signal(signum, handler)
        self._saved.clear()
        return False

    @contextlib.contextmanager
    def finishing_frames(self):
        self._graceful = True
        try:
            yield
        finally:
            self._graceful = False

    def _handle(self, signum, frame):
        first = self.requested is None
        self.requested = signum
        if not (first and self._graceful):
            raise RunStopped(signum)


class RunStopped(BaseException):
    """The run was stopped by a signal at once (not between frames); ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def stop_exit_code(signum: int) -> int:
    """The exit code of a run stopped by ``signum``: 130 for SIGINT, 143 for SIGTERM, else 128 + the number."""
    return EXIT_INTERRUPTED if signum == signal.SIGINT else EXIT_TERMINATED if signum == signal.SIGTERM else 128 + signum
