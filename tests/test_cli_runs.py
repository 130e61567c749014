"""A user's first hour with ``turbsph run``: folders holding another run, signals, extending a run,
the summary, ``--conventional``, the domain walls and ``--preview``.

Each test runs the CLI in a subprocess on ``sample_scenes/quick.toml`` (a few frames, CPU) and
says in its docstring which piece of ``pipelines/cli.py`` was broken on purpose to see it fail.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from test_cli import QUICK, REPO, assert_bad_input, cli_env, pvd_entries, run_cli

CPU = ("--device", "cpu")


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_a_run_of_another_scene_in_the_folder_is_refused(tmp_path):
    """A different scene into a folder holding a run: one line naming the folder and the other scene, exit 2,
    nothing touched; ``--overwrite`` replaces run.json and leaves no stale checkpoint.

    Broken on purpose (the ``_other_scene_in`` check in ``_prepare_out_dir`` removed): the second run
    silently replaced run.json, timings.csv and checkpoint.npz and this test failed.
    """
    out = tmp_path / "shared"
    first = run_cli("run", QUICK, "--out", out, "--frames", "1", *CPU, "--quiet")
    assert first.returncode == 0, first.stderr[-3000:]
    before = _files(out)
    other = run_cli("run", QUICK, "--out", out, "--frames", "1", *CPU, "--set", 'name="other"')
    assert_bad_input(other, str(out), "another scene", "'quick'", "--overwrite")
    assert _files(out) == before, "the refused run changed the folder"

    replaced = run_cli("run", QUICK, "--out", out, "--frames", "1", *CPU, "--set", 'name="other"', "--overwrite", "--quiet",
                       "--checkpoint-every", "0")
    assert replaced.returncode == 0, replaced.stderr[-3000:]
    assert json.loads((out / "run.json").read_text())["scene"]["name"] == "other"
    assert not (out / "checkpoint.npz").exists(), "--overwrite leaves the replaced run's checkpoint behind"


def _start(out: Path, *extra: str, ignore_sigint: bool = False) -> subprocess.Popen:
    def preexec():  # a non-interactive shell starts background jobs with SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    return subprocess.Popen(
        [sys.executable, "-m", "turbsph.pipelines.cli", "run", str(QUICK), "--out", str(out), "--frames", "500", *CPU, *extra],
        cwd=REPO, env=cli_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=preexec if ignore_sigint else None,
    )


def _signal_after_frame(proc: subprocess.Popen, signum: int, frame: int, out: Path) -> tuple[str, dict]:
    """Wait for progress line ``frame``, read run.json as it is then, send ``signum``; (stderr, that record)."""
    seen = []
    try:
        for line in proc.stderr:
            seen.append(line)
            if line.startswith(f"frame {frame}/"):
                break
        running = json.loads((out / "run.json").read_text())
        proc.send_signal(signum)
        _, rest = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return "".join(seen) + rest, running


@pytest.mark.parametrize("signum, code, ignore_sigint", [(signal.SIGTERM, 143, False), (signal.SIGINT, 130, True)],
                         ids=["SIGTERM", "SIGINT-in-a-non-interactive-job"])
def test_a_signal_stops_the_run_after_its_frame_and_says_how_to_resume(tmp_path, signum, code, ignore_sigint):
    """SIGTERM (or SIGINT with SIGINT ignored, as a script's background job): every frame kept, run.json says
    "stopped", a checkpoint after the last frame, one line naming ``turbsph run --resume DIR``; the resume
    continues it. run.json is there while the run goes on (status "running").

    Broken on purpose (no ``StopSignals`` handlers): SIGTERM killed the process with no message and run.json said
    "running"; the ignored SIGINT did nothing and the run went on to frame 500 (timeout). Both failed.
    """
    out = tmp_path / "stopped"
    stderr, running = _signal_after_frame(_start(out, ignore_sigint=ignore_sigint), signum, 2, out)
    assert running["status"] == "running" and running["exit_code"] is None and running["frames_done"] >= 1
    assert "Traceback" not in stderr, stderr[-3000:]
    last = stderr.strip().splitlines()[-1]
    assert f"turbsph run --resume {out}" in last and signal.Signals(signum).name in last, stderr[-3000:]
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "stopped" and record["exit_code"] == code and record["stopped_by"] == signal.Signals(signum).name
    entries = pvd_entries(out / "quick.pvd")
    done = record["frames_done"]
    assert [f for _, f in entries] == [f"quick_{i:06d}.vtu" for i in range(done + 1)]
    assert all((out / f).is_file() for _, f in entries) and not list(out.glob(".*tmp"))
    assert record["checkpoint_frame"] == done, "the run stopped between frames: its checkpoint is after the last one"
    assert f"frames 0..{done} of 500 are kept" in last

    resumed = run_cli("run", "--resume", out, "--frames", str(done + 1), "--quiet")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert len(pvd_entries(out / "quick.pvd")) == done + 2


def test_resume_frames_extends_a_finished_run_bitwise(tmp_path):
    """``turbsph run --resume DIR --frames N`` on a finished run writes frames up to N, equal (bitwise, CPU) to an
    uninterrupted N-frame run; output.frames becomes N in run.json and the checkpoint. Fewer frames than done: refused.

    Broken on purpose (``_resume_point`` ignoring ``--frames``): nothing was extended, this test failed.
    """
    import pyvista as pv

    short, full = tmp_path / "short", tmp_path / "full"
    for out, frames in ((short, "1"), (full, "3")):
        proc = run_cli("run", QUICK, "--out", out, "--frames", frames, *CPU, "--quiet")
        assert proc.returncode == 0, proc.stderr[-3000:]
    extended = run_cli("run", "--resume", short, "--frames", "3")
    assert extended.returncode == 0, extended.stderr[-3000:]
    assert "turbsph: done: frames 2..3" in extended.stderr, extended.stderr
    assert [f for _, f in pvd_entries(short / "quick.pvd")] == [f"quick_{i:06d}.vtu" for i in range(4)]
    for i in range(4):
        a, b = pv.read(short / f"quick_{i:06d}.vtu"), pv.read(full / f"quick_{i:06d}.vtu")
        assert np.array_equal(a.points, b.points) and np.array_equal(a.point_data["velocity"], b.point_data["velocity"]), i
    assert json.loads((short / "run.json").read_text())["scene"]["output"]["frames"] == 3
    again = run_cli("run", "--resume", short, "--quiet")
    assert again.returncode == 0 and len(pvd_entries(short / "quick.pvd")) == 4, "the checkpoint holds the extended scene"
    assert_bad_input(run_cli("run", "--resume", short, "--frames", "2"), "--frames must be at least 3")


def test_conventional_twin_summary_walls_and_preview(tmp_path):
    """``--conventional`` sets the four turbulence keys (over any ``--set`` of them) and the ``<folder>_conventional`` run folder; the run ends with
    a summary (steps/s with decimals, disk used, the ParaView line), writes the domain walls once
    (``quick_domain.vtp``: open top and periodic z left out) and ``--preview`` a PNG.

    Broken on purpose, one at a time: ``CONVENTIONAL_OVERRIDES`` emptied (record's turbulence unchanged), the
    ``_print_summary`` call removed, ``_write_domain_walls`` skipped, ``_write_preview`` skipped: each failed here.
    """
    import pyvista as pv
    from matplotlib.image import imread

    base = tmp_path / "tank"
    method = ("--set", "turbulence.hermite=true", "--set", "turbulence.normal.k=1")  # quick.toml alone runs no turbulence
    proc = run_cli("run", QUICK, "--frames", "2", *CPU, *method, "--conventional", "--preview",
                   "--set", f'output.directory="{base}"', "--set", "domain.open_top=true", "--set", 'domain.periodic=["z"]')
    out = tmp_path / "tank_conventional"
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not base.exists() and out.is_dir()
    turbulence = json.loads((out / "run.json").read_text())["scene"]["turbulence"]
    assert turbulence["hermite"] is False and all(turbulence[s]["k"] == 0 for s in ("large", "normal", "small"))

    lines = proc.stderr.strip().splitlines()
    estimate = next(line for line in lines if line.startswith("turbsph: frame 1 is "))
    assert "free" in estimate and str(out) in estimate
    summary = next(line for line in lines if line.startswith("turbsph: done: "))
    assert re.search(r"2 frames .* in \d+:\d\d:\d\d, [\d,]+ steps \(\d+\.\d+ steps/s, [\d.e+]+ particle-steps/s\), [\d.]+ [kM]B in ", summary), summary
    assert f"paraview {out / 'quick.pvd'}" in proc.stderr
    progress = [line for line in lines if line.startswith("frame ")]
    assert all(re.search(r"\d+\.\d+ steps/s", line) for line in progress), progress

    walls = pv.read(out / "quick_domain.vtp")
    assert walls.n_cells == 6, "x-, x+ and y- walls, two triangles each (y+ open, z periodic)"
    assert np.allclose(walls.bounds, (0.0, 0.8, 0.0, 0.5, 0.0, 0.24))
    image = imread(out / "preview.png")
    assert image.shape[0] > 100 and image[..., :3].std() > 0.05, "the preview is blank"


def test_extending_an_emitter_run_grows_its_capacity(tmp_path):
    """The stream (an emitter) at 4 cm: 2 frames then ``--resume --frames 4`` equals an uninterrupted 4-frame run
    bitwise, with the 4-frame run's particle capacity (emitters emit for longer).

    Broken on purpose (``_restore`` not raising the stored capacity): "checkpoint capacity 24 differs from this
    scene's 48 particles", exit 2; failed.
    """
    import pyvista as pv

    stream = REPO / "sample_scenes" / "stream.toml"
    settings = ("--set", "particles.spacing=0.04", *CPU, "--quiet")
    short, full = tmp_path / "short", tmp_path / "full"
    for out, frames in ((short, "2"), (full, "4")):
        proc = run_cli("run", stream, "--out", out, "--frames", frames, *settings)
        assert proc.returncode == 0, proc.stderr[-3000:]
    extended = run_cli("run", "--resume", short, "--frames", "4", "--quiet")
    assert extended.returncode == 0, extended.stderr[-3000:]
    for i in range(5):
        a, b = pv.read(short / f"stream_{i:06d}.vtu"), pv.read(full / f"stream_{i:06d}.vtu")
        assert a.n_points == b.n_points and np.array_equal(a.points, b.points), i
    assert a.field_data["capacity"][0] == b.field_data["capacity"][0] > pv.read(short / "stream_000002.vtu").field_data["capacity"][0]
