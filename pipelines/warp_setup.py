"""Warp initialised for the command line: no banner, no module-load lines, no driver noise; the device to run on."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from typing import Optional, Sequence

from turbsph.pipelines.errors import CliError

# Lines the Warp native library prints on its own (C stderr) that the CLI replaces with its own message.
_NATIVE_NOISE = ("Warp CUDA warning: Could not find or load the NVIDIA CUDA driver",)


@contextlib.contextmanager
def _filtered_native_stderr(drop: Sequence[str] = _NATIVE_NOISE):
    """Capture what native code writes to file descriptor 2 and pass on all but the ``drop`` lines."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # stderr is not a real file (embedded use)
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as capture:
        os.dup2(capture.fileno(), fd)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, fd)
            os.close(saved)
            capture.seek(0)
            for line in capture.read().decode("utf-8", "replace").splitlines():
                if line.strip() and not line.startswith(tuple(drop)):
                    print(line, file=sys.stderr)


def init_warp():
    """Import and initialise Warp without its banner, module-load lines or driver noise."""
    import warp as wp

    wp.config.log_level = getattr(wp, "LOG_WARNING", 30)  # Warp >= 1.10: no banner, no "Module ... load" lines
    wp.config.quiet = True  # older Warp
    with _filtered_native_stderr():
        wp.init()
    return wp


def resolve_device(requested: Optional[str]) -> str:
    """``requested``, or cuda when present (else cpu); a one-line error for cuda where there is none."""
    wp = init_warp()
    if requested is None:
        return "cuda" if wp.is_cuda_available() else "cpu"
    if requested == "cuda" and not wp.is_cuda_available():
        raise CliError("--device cuda: no CUDA device is available here (use --device cpu)")
    return requested
