"""The CLI's exit codes, its user-facing error and its one-line argument parser.

Imported by ``turbsph.pipelines.cli`` and every verb module (``turbsph.pipelines.figure_cli``), so
that they share one ``CliError`` class whichever module runs as ``__main__``.

Exit codes
----------
0 done; 1 internal error (a bug); 2 bad input (scene, options, files, output
folder, device); 3 the simulation went unstable (good frames kept); 4 output
could not be written (earlier frames kept); 130 interrupted (SIGINT, Ctrl-C);
143 terminated (SIGTERM), 128 + the signal number as shells report it.
"""

from __future__ import annotations

import argparse
import signal

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_UNSTABLE = 3
EXIT_OUTPUT = 4
EXIT_INTERRUPTED = 128 + signal.SIGINT  # 130
EXIT_TERMINATED = 128 + signal.SIGTERM  # 143


class CliError(Exception):
    """A user-facing error: a one-line message and the exit code it ends the command with."""

    def __init__(self, message: str, code: int = EXIT_BAD_INPUT):
        super().__init__(message)
        self.code = code


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are a :class:`CliError` (one line, exit 2), not a usage dump."""

    def error(self, message):
        raise CliError(f"{self.prog}: {message}")
