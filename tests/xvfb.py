"""ParaView test helpers: one Xvfb X server for pvbatch renders (Debian's build needs an X server), and the
environment ParaView's own Python runs in."""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import subprocess
import time
from pathlib import Path

XVFB = shutil.which("Xvfb")


def paraview_env(display: str | None = None) -> dict:
    """ParaView brings its own Python, VTK and numpy: keep the venv's out of its way (and set DISPLAY if given)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "DISPLAY")}
    if display:
        env["DISPLAY"] = display
    return env


def _free_display(first: int) -> int:
    for number in range(first, first + 110):
        if not Path(f"/tmp/.X{number}-lock").exists() and not Path(f"/tmp/.X11-unix/X{number}").exists():
            return number
    raise RuntimeError(f"no free X display number in {first}..{first + 109}")


@contextlib.contextmanager
def xvfb_server(*, screen: str = "1024x768x24", first_display: int = 90, attempts: int = 5):
    """Start Xvfb, yield its DISPLAY string (":N"), stop it afterwards.

    ``-displayfd`` makes Xvfb write its display number once it accepts
    connections (the socket file appears a little earlier). ``-noreset`` keeps
    it from resetting when pvbatch closes its first connection, which would
    make pvbatch's next connection fail now and then ("bad X server
    connection"). The pipe stays open while the server runs: Xvfb dies if it
    cannot write to it.
    """
    proc = ready_r = None
    for _attempt in range(attempts):
        number = _free_display(first_display)
        ready_r, ready_w = os.pipe()
        proc = subprocess.Popen(
            [XVFB, f":{number}", "-screen", "0", screen, "-nolisten", "tcp", "-noreset", "-displayfd", str(ready_w)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, pass_fds=(ready_w,),
        )
        os.close(ready_w)
        answer = b""
        deadline = time.monotonic() + 20
        while answer.strip() != str(number).encode() and proc.poll() is None and time.monotonic() < deadline:
            if select.select([ready_r], [], [], 0.2)[0]:
                chunk = os.read(ready_r, 64)
                if not chunk:
                    break
                answer += chunk
        if proc.poll() is None and answer.strip() == str(number).encode():
            break
        proc.kill()
        proc.wait()
        os.close(ready_r)
        proc = ready_r = None
    if proc is None:
        raise RuntimeError("Xvfb did not start")
    try:
        yield f":{number}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        os.close(ready_r)
