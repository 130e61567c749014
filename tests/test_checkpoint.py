"""Checkpoints and ``turbsph run --resume`` (solver/checkpoint.py, pipelines/cli.py).

The kill test runs the CLI as a user would: a run of ``quick.toml`` is SIGKILLed
mid-run, ``--resume`` continues it, and every frame must equal the frame of an
uninterrupted run (bit for bit on the CPU). The other tests are in-process:
state round trips with the full turbulence method and with emitters and
outflow, the refusals of ``--resume``, damaged checkpoint files, and a disk
that fills up under the CLI (exit 4, earlier frames intact).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from test_cli import QUICK, REPO, cli_env, pvd_entries

# Shrunk from 12 frames, killed after frame 7 (checkpoint 6): the same kill between checkpoints and six resumed
# frames, five frames fewer to run (the kill fixture: about 19 s -> 14 s).
FRAMES, EVERY, KILL_AFTER = 9, 3, 5


def _cli_popen(*args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "turbsph.pipelines.cli", *map(str, args)],
        cwd=REPO, env=cli_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _frame_files(entries) -> list[str]:
    return [f for _, f in entries]


# --------------------------------------------------------------------------- kill and resume (subprocesses)


@pytest.fixture(scope="module")
def killed_and_resumed(tmp_path_factory):
    """(uninterrupted run folder, killed-then-resumed run folder, resume process, what the kill left)."""
    base = tmp_path_factory.mktemp("resume")
    ref, run = base / "ref", base / "run"
    common = ("--frames", FRAMES, "--checkpoint-every", EVERY, "--device", "cpu", "--quiet")
    reference = _cli_popen("run", QUICK, "--out", ref, *common)  # runs beside the one that gets killed
    victim = _cli_popen("run", QUICK, "--out", run, *common)
    pvd, wanted = run / "quick.pvd", f"quick_{KILL_AFTER:06d}.vtu"
    deadline = time.monotonic() + 150
    try:
        while time.monotonic() < deadline and victim.poll() is None:
            try:
                if wanted in pvd.read_text():
                    break
            except OSError:  # not written yet (or being replaced)
                pass
            time.sleep(0.01)
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=30)
    finally:
        if victim.poll() is None:
            victim.kill()
    left = {"returncode": victim.returncode, "listed": _frame_files(pvd_entries(pvd)), "checkpoint": json.loads(_meta_text(run))}
    resumed = subprocess.run(
        [sys.executable, "-m", "turbsph.pipelines.cli", "run", "--resume", str(run), "--device", "cpu", "--checkpoint-every", str(EVERY)],
        cwd=REPO, env=cli_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=180,
    )
    _, ref_err = reference.communicate(timeout=180)
    assert reference.returncode == 0, ref_err[-3000:]
    return ref, run, resumed, left


def _meta_text(folder: Path) -> str:
    from turbsph.solver.checkpoint import read_checkpoint

    return json.dumps(read_checkpoint(folder).meta)


def test_kill_left_a_checkpoint_before_the_kill(killed_and_resumed):
    _, _, _, left = killed_and_resumed
    assert left["returncode"] == -signal.SIGKILL, "the run finished before it could be killed"
    assert len(left["listed"]) >= KILL_AFTER + 1
    k = left["checkpoint"]["frame_index"]
    assert k % EVERY == 0 and KILL_AFTER - EVERY <= k <= KILL_AFTER, k
    assert left["checkpoint"]["scene"]["output"]["frames"] == FRAMES


def test_resume_exits_0_and_says_where_it_resumed(killed_and_resumed):
    _, run, resumed, left = killed_and_resumed
    report = f"rc={resumed.returncode}\n{resumed.stderr[-3000:]}"
    assert resumed.returncode == 0 and "Traceback" not in resumed.stderr, report
    assert f"resumed after frame {left['checkpoint']['frame_index']}" in resumed.stderr, report
    progress = [line.split()[1] for line in resumed.stderr.splitlines() if line.startswith("frame ")]
    assert progress == [f"{i}/{FRAMES}" for i in range(left["checkpoint"]["frame_index"] + 1, FRAMES + 1)], report
    record = json.loads((run / "run.json").read_text())
    assert record["exit_code"] == 0 and record["frames_done"] == FRAMES
    assert record["resumed_after_frame"] == left["checkpoint"]["frame_index"]


def test_resumed_series_is_complete_and_readable(killed_and_resumed):
    from turbsph.vtk_io import read_series

    _, run, _, _ = killed_and_resumed
    entries = pvd_entries(run / "quick.pvd")
    assert _frame_files(entries) == [f"quick_{i:06d}.vtu" for i in range(FRAMES + 1)], "each frame listed exactly once, in order"
    assert np.allclose([t for t, _ in entries], [0.04 * i for i in range(FRAMES + 1)], rtol=0, atol=1e-12)
    assert sorted(p.name for p in run.glob("*.vtu")) == _frame_files(entries), "no stray frame files"
    assert not list(run.glob(".*tmp")), "no temporary files are left behind"
    series = read_series(run / "quick.pvd")
    assert len(series) == FRAMES + 1
    for i in range(FRAMES + 1):
        assert np.isfinite(series.arrays(i)["points"]).all()  # every listed file reads
    rows = (run / "timings.csv").read_text().strip().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == list(range(1, FRAMES + 1)), f"timings: frames 1..{FRAMES} once each"
    from turbsph.solver.checkpoint import read_checkpoint

    assert read_checkpoint(run).frame_index == FRAMES, "a checkpoint after the last frame"


def test_resumed_frames_equal_the_uninterrupted_run(killed_and_resumed):
    from turbsph.vtk_io import read_series

    ref, run, _, _ = killed_and_resumed
    a, b = read_series(ref / "quick.pvd"), read_series(run / "quick.pvd")
    assert len(a) == len(b) == FRAMES + 1
    assert list(a.times) == list(b.times)
    inexact = []
    for i in range(FRAMES + 1):
        fa, fb = a.arrays(i), b.arrays(i)
        assert set(fa) == set(fb), i
        for name in fa:
            x, y = np.asarray(fa[name]), np.asarray(fb[name])
            assert x.shape == y.shape and x.dtype == y.dtype, (i, name)
            if x.dtype.kind == "f":
                scale = max(float(np.abs(x).max(initial=0.0)), 1e-30)
                assert np.abs(x - y).max(initial=0.0) <= 1e-6 * scale, f"frame {i} {name}"
            if not np.array_equal(x, y):
                inexact.append((i, name))
    assert not inexact, f"on the CPU the continuation is bit-identical; differs: {inexact}"


# --------------------------------------------------------------------------- state round trips (in-process)

TURBULENCE = (
    "turbulence.hermite=true", "turbulence.large.k=0.5", "turbulence.normal.k=1.0", "turbulence.small.k=0.05",
    "turbulence.large.regenerate_every=3",  # frame 2's checkpoint must carry frame 0's kernels
)


def _frames_equal(fa, fb) -> bool:
    same = fa.index == fb.index and fa.step == fb.step and fa.time == fb.time and np.array_equal(fa.positions, fb.positions)
    return same and fa.point_data.keys() == fb.point_data.keys() and all(np.array_equal(fa.point_data[k], fb.point_data[k]) for k in fa.point_data)


def _continue_from_checkpoint(scene, tmp_path, checkpoint_at: int, frames: int):
    """Frames checkpoint_at+1..frames of an uninterrupted run and of a run restored from a checkpoint file."""
    from turbsph.solver.checkpoint import read_checkpoint, restore_simulation, write_checkpoint
    from turbsph.solver.simulation import Simulation

    a = Simulation(scene, device="cpu")
    ref = []
    for _ in range(frames):
        a.advance_frame()
        ref.append(a.frame())
        if a.frame_index == checkpoint_at:
            write_checkpoint(tmp_path, a, scene_file="test", overrides=["x=1"])
    ck = read_checkpoint(tmp_path)
    assert ck.frame_index == checkpoint_at and ck.meta["overrides"] == ["x=1"]
    b = restore_simulation(ck, device="cpu")
    assert b.frame_index == checkpoint_at
    got = []
    for _ in range(frames - checkpoint_at):
        b.advance_frame()
        got.append(b.frame())
    return a, b, ref[checkpoint_at:], got


def test_round_trip_with_the_full_turbulence_method(tmp_path):
    from turbsph.solver.scene import load_scene

    scene = load_scene(QUICK, ["particles.spacing=0.04", "output.frames=4", *TURBULENCE])
    a, b, ref, got = _continue_from_checkpoint(scene, tmp_path, checkpoint_at=2, frames=4)
    assert set(a.turbulence.scales) == {"large", "normal", "small"} and a.turbulence.kernels.count > 0
    assert b.turbulence.kernels.generations == a.turbulence.kernels.generations
    for fa, fb in zip(ref, got):
        assert _frames_equal(fa, fb), fa.index
    assert "vorticity_large" in got[-1].point_data


def test_round_trip_with_dfsph_keeps_its_warm_start(tmp_path):
    """DFSPH carries its warm starts and, on the surface-carried density, its offset between steps: a resumed run is
    bitwise the uninterrupted one only if they are checkpointed (broken on purpose: the warm starts left out of the
    state dict; the frames after the resume differed; the offset left out on loading: the same)."""
    from turbsph.solver.scene import load_scene

    scene = load_scene(QUICK, ["particles.spacing=0.04", "output.frames=4", "solver.method=dfsph", "solver.dfsph.density=surface_carried"])
    a, b, ref, got = _continue_from_checkpoint(scene, tmp_path, checkpoint_at=2, frames=4)
    assert set(a.pressure.carried_arrays()) == {"stored_density", "stored_divergence", "surface_offset"}
    for fa, fb in zip(ref, got):
        assert _frames_equal(fa, fb), fa.index


EMITTER_SCENE = {
    "name": "outflow",
    "domain": {"lo": [0.0, 0.0, 0.0], "hi": [0.6, 0.4, 0.24], "open_faces": ["x-"]},
    "particles": {"spacing": 0.04},
    "fluid_blocks": [{"lo": [0.0, 0.0, 0.0], "hi": [0.2, 0.16, 0.24], "velocity": [-2.0, 0.0, 0.0]}],
    "emitters": [{"center": [0.55, 0.2, 0.12], "direction": [-1.0, 0.0, 0.0], "radius": 0.06, "speed": 1.5, "start": 0.0, "stop": 0.5}],
    "solver": {"method": "wcsph"},
    "output": {"frames": 5, "frame_rate": 25.0},
}


@pytest.mark.parametrize("vorticity", [False, True], ids=["plain", "normal-scale vorticity"])
def test_round_trip_with_emitters_and_outflow(tmp_path, vorticity):
    from turbsph.solver.scene import scene_from_dict

    data = json.loads(json.dumps(EMITTER_SCENE))
    if vorticity:  # new particles in slots freed by the outflow must not inherit the carried vorticity left there
        data["turbulence"] = {"normal": {"k": 1.0}}
    scene = scene_from_dict(data)
    a, b, ref, got = _continue_from_checkpoint(scene, tmp_path, checkpoint_at=3, frames=5)
    assert a.sources.emitted > 0 and a.sources.removed > 0, "the scene must emit and remove particles before the checkpoint"
    assert (b.sources.emitted, b.sources.removed, b.sources.next_id) == (a.sources.emitted, a.sources.removed, a.sources.next_id)
    for fa, fb in zip(ref, got):
        assert _frames_equal(fa, fb), fa.index


def test_state_that_does_not_fit_is_refused(tmp_path):
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    coarse = Simulation(load_scene(QUICK, ["particles.spacing=0.04"]), device="cpu")
    data = coarse.state_dict()
    other = Simulation(load_scene(QUICK, ["particles.spacing=0.05"]), device="cpu")
    with pytest.raises(ValueError, match="capacity"):
        other.load_state_dict(data)
    turbulent = Simulation(load_scene(QUICK, ["particles.spacing=0.04", *TURBULENCE]), device="cpu")
    with pytest.raises(ValueError, match="vorticity scales"):
        turbulent.load_state_dict(data)
    del data["state.rho"]
    with pytest.raises(ValueError, match="state.rho"):
        coarse.load_state_dict(data)


# --------------------------------------------------------------------------- damaged or missing files


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory):
    from turbsph.solver.checkpoint import write_checkpoint
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    folder = tmp_path_factory.mktemp("ck")
    sim = Simulation(load_scene(QUICK, ["particles.spacing=0.04"]), device="cpu")
    write_checkpoint(folder, sim)
    return folder / "checkpoint.npz"


@pytest.mark.parametrize("damage", ["truncated", "flipped byte", "not a zip", "other npz", "empty"])
def test_damaged_checkpoint_gives_one_line_error(tmp_path, small_checkpoint, damage):
    from turbsph.solver.checkpoint import CheckpointError, read_checkpoint

    raw = small_checkpoint.read_bytes()
    bad = tmp_path / "checkpoint.npz"
    if damage == "truncated":
        bad.write_bytes(raw[: len(raw) // 2])
    elif damage == "flipped byte":
        mid = len(raw) // 3  # inside the first arrays' data: the zip CRC catches it
        bad.write_bytes(raw[:mid] + bytes([raw[mid] ^ 0xFF]) + raw[mid + 1:])
    elif damage == "not a zip":
        bad.write_text("hello")
    elif damage == "other npz":
        np.savez(bad, a=np.zeros(3))
    else:
        bad.write_bytes(b"")
    with pytest.raises(CheckpointError) as info:
        read_checkpoint(tmp_path)
    assert "\n" not in str(info.value) and str(bad) in str(info.value)


def test_failed_checkpoint_write_keeps_the_old_one(tmp_path, small_checkpoint, monkeypatch):
    from turbsph.solver.checkpoint import CheckpointWriteError, read_checkpoint, write_checkpoint
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    target = tmp_path / "checkpoint.npz"
    target.write_bytes(small_checkpoint.read_bytes())
    before = target.read_bytes()
    sim = Simulation(load_scene(QUICK, ["particles.spacing=0.04"]), device="cpu")
    sim.advance_frame()

    def full_disk(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(CheckpointWriteError) as info:
        write_checkpoint(tmp_path, sim)
    monkeypatch.undo()
    assert info.value.errno == errno.ENOSPC and str(info.value) == f"cannot write checkpoint {target}: No space left on device"
    assert target.read_bytes() == before and read_checkpoint(tmp_path).frame_index == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.npz"], "the temporary file is removed"


# --------------------------------------------------------------------------- the CLI, in-process


def _main(capsys, *argv) -> tuple[int, list[str]]:
    from turbsph.pipelines.cli import main

    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    return code, [line for line in err.splitlines() if line.strip()]


@pytest.mark.parametrize(
    "extra, needles",
    [
        ((QUICK,), ["takes no SCENE"]),
        (("--set", "solver.cfl=0.2"), ["takes no --set"]),
        (("--conventional",), ["takes no --conventional"]),
        (("--out", "x"), ["takes no --out"]),
    ],
)
def test_resume_refuses_scene_and_scene_options(tmp_path, capsys, extra, needles):
    code, lines = _main(capsys, "run", "--resume", tmp_path, *extra)
    assert code == 2 and len(lines) == 1 and lines[0].startswith("turbsph: error: "), lines
    for needle in needles:
        assert needle in lines[0], lines


def test_resume_refuses_a_folder_without_checkpoint(tmp_path, capsys):
    code, lines = _main(capsys, "run", "--resume", tmp_path)
    assert code == 2 and len(lines) == 1 and "no checkpoint in" in lines[0] and str(tmp_path) in lines[0], lines
    code, lines = _main(capsys, "run", "--resume", tmp_path / "missing")
    assert code == 2 and len(lines) == 1 and "not found" in lines[0], lines


def test_resume_refuses_a_series_that_lost_frames(tmp_path, capsys):
    out = tmp_path / "run"
    code, lines = _main(capsys, "run", QUICK, "--out", out, "--frames", "2", "--set", "particles.spacing=0.04", "--device", "cpu", "--quiet", "--checkpoint-every", "1")
    assert code == 0, lines
    (out / "quick_000001.vtu").unlink()
    code, lines = _main(capsys, "run", "--resume", out, "--device", "cpu")
    assert code == 2 and len(lines) == 1 and "lacks frame(s) 1" in lines[0], lines


def test_resume_of_a_complete_run_does_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    args = ("--set", "particles.spacing=0.04", "--device", "cpu", "--quiet")
    assert _main(capsys, "run", QUICK, "--out", out, "--frames", "2", *args)[0] == 0
    before = {p.name: p.read_bytes() for p in out.glob("*.vtu")}
    code, lines = _main(capsys, "run", "--resume", out, "--device", "cpu")
    assert code == 0 and any("nothing to resume" in line for line in lines), lines
    assert {p.name: p.read_bytes() for p in out.glob("*.vtu")} == before
    assert [f for _, f in pvd_entries(out / "quick.pvd")] == [f"quick_{i:06d}.vtu" for i in range(3)]


@pytest.mark.parametrize("fail_on", ["frame", "checkpoint"])
def test_disk_full_under_the_cli_exits_4_and_keeps_earlier_frames(tmp_path, capsys, monkeypatch, fail_on):
    """os.replace fails with ENOSPC for frame 3 (or for the checkpoint after frame 2): exit 4, one line, frames 0..2 intact."""
    from turbsph.vtk_io import read_series

    out = tmp_path / "full"
    real_replace = os.replace
    target = out / ("quick_000003.vtu" if fail_on == "frame" else "checkpoint.npz")
    calls = {"checkpoint": 0}

    def replace(src, dst):
        if Path(dst) == target:
            calls["checkpoint"] += 1
            if fail_on == "frame" or calls["checkpoint"] == 3:  # checkpoints after frames 0, 1, then 2 fails
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    code, lines = _main(capsys, "run", QUICK, "--out", out, "--frames", "5", "--set", "particles.spacing=0.04", "--device", "cpu", "--quiet", "--checkpoint-every", "1")
    monkeypatch.undo()
    assert code == 4, lines
    assert len(lines) == 1 and lines[0].startswith("turbsph: error: ") and "No space left on device" in lines[0], lines
    assert str(target) in lines[0], lines
    kept = 3  # frame 3 never lands / the failed checkpoint after frame 2 stops the run
    assert [f for _, f in pvd_entries(out / "quick.pvd")] == [f"quick_{i:06d}.vtu" for i in range(kept)]
    series = read_series(out / "quick.pvd")
    for i in range(kept):
        assert np.isfinite(series.arrays(i)["points"]).all()
    assert not list(out.glob(".*tmp")), "no temporary files are left behind"
    assert json.loads((out / "run.json").read_text())["exit_code"] == 4


def test_resume_after_a_full_disk_rewrites_both_series_identically(tmp_path, capsys, monkeypatch):
    """The disk fills up at the last checkpoint (frame 4); after space is freed, --resume continues from frame 2.

    With the instant-kernel series on, frames 3 and 4 of both series come out byte for byte as before.
    """
    out = tmp_path / "run"
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst) == out / "checkpoint.npz" and json.loads(_meta_after(src))["frame_index"] == 4:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    code, lines = _main(capsys, "run", QUICK, "--out", out, "--frames", "4", "--checkpoint-every", "2", "--device", "cpu", "--quiet",
                        "--set", "particles.spacing=0.04", *[a for t in TURBULENCE for a in ("--set", t)], "--set", "turbulence.kernel_output=true")
    monkeypatch.undo()
    assert code == 4 and "cannot write checkpoint" in lines[-1], lines
    names = [f"quick_{i:06d}.vtu" for i in (3, 4)] + [f"quick_kernels_{i:06d}.vtu" for i in (3, 4)]
    before = {n: (out / n).read_bytes() for n in names}
    code, lines = _main(capsys, "run", "--resume", out, "--quiet")  # no --device: the checkpoint's (cpu)
    assert code == 0, lines
    assert {n: (out / n).read_bytes() for n in names} == before
    for series, first in (("quick", 0), ("quick_kernels", 1)):  # kernels exist from the first step on
        assert [f for _, f in pvd_entries(out / f"{series}.pvd")] == [f"{series}_{i:06d}.vtu" for i in range(first, 5)]
    from turbsph.solver.checkpoint import read_checkpoint

    assert read_checkpoint(out).frame_index == 4


def _meta_after(tmp_file) -> str:
    with np.load(tmp_file, allow_pickle=False) as npz:
        return npz["meta.json"].tobytes().decode()


def test_round_trip_keeps_the_wall_nets_count(tmp_path):
    """The run's count of netted particle-steps lives in the health flags the checkpoint carries: a restored run counts
    on from it; a checkpoint from before the net's counters (4 flag slots) loads with the count 0. Broken on purpose:
    the count not read back on loading (``reset_wall_net`` left out: the restored run reported 0)."""
    from turbsph.solver.advection import FLAG_COUNT, FLAG_NETTED
    from turbsph.solver.checkpoint import read_checkpoint, restore_simulation, write_checkpoint
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    sim = Simulation(load_scene(QUICK, ["particles.spacing=0.04"]), device="cpu")
    sim.advance_frame()
    flags = sim.state.flags.numpy()
    flags[FLAG_NETTED] = 10_000  # as if the net had stopped 10,000 particle-steps (a breach if counted as this frame's)
    sim.state.flags.assign(flags)
    write_checkpoint(tmp_path, sim)
    ck = read_checkpoint(tmp_path)
    assert ck.arrays["state.flags"].shape == (FLAG_COUNT,)
    restored = restore_simulation(ck, device="cpu")
    assert restored.health.wall_net_total == 10_000
    restored.advance_frame()
    assert restored.health.wall_net_total == 10_000 and restored.frame().field_data["wall_net"] == 0

    ck.arrays["state.flags"] = ck.arrays["state.flags"][:4]  # the layout before the net
    older = restore_simulation(ck, device="cpu")
    assert older.health.wall_net_total == 0 and older.state.flags.numpy().shape == (FLAG_COUNT,)
    older.advance_frame()
