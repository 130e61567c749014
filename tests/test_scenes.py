"""The paper's scenes: emitters, outflow, bounded particle counts, and the figure frames."""

import math

import numpy as np
import pytest

from turbsph.solver.emitter import disk_lattice, emission_rate, emitted_by
from turbsph.solver.scene import CONVENTIONAL_OVERRIDES, load_scene
from turbsph.solver.simulation import Simulation
from paths import SCENES

FIGURE_FRAMES = {"stream": [50, 77, 87, 100, 103, 117, 147, 150, 177], "dam_break": [50, 100, 150], "dam_break_sphere": [50, 100, 150]}
CONVENTIONAL = list(CONVENTIONAL_OVERRIDES)


def test_disk_lattice_is_a_lattice_inside_the_disk():
    d = 0.0125
    pts = disk_lattice((1.0, 0.3, 0.4), (-1.0, 0.0, 0.0), 0.08, d)
    assert np.allclose(pts[:, 0], 1.0)
    r = np.linalg.norm(pts[:, 1:] - [0.3, 0.4], axis=1)
    assert r.max() <= 0.08
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(len(pts))
    assert dist.min() == pytest.approx(d, rel=1e-9)
    assert abs(len(pts) - math.pi * 0.08**2 / d**2) < 0.1 * len(pts)


def test_stream_scene_matches_the_paper():
    scene = load_scene(SCENES / "stream.toml")
    em = scene.emitters[0]
    t150 = 150 / scene.output.frame_rate
    emitted = emitted_by(em, scene.particles.spacing, t150)
    print("emitted by frame 150:", emitted, "rate", emission_rate(em, scene.particles.spacing))
    assert 40_000 <= emitted <= 50_000  # the paper: about 45,000 particles at frame 150
    assert scene.output.frames >= max(FIGURE_FRAMES["stream"])
    assert [o.shape for o in scene.obstacles].count("cylinder") == 2 and [o.shape for o in scene.obstacles].count("sphere") == 1
    dam = load_scene(SCENES / "dam_break.toml")
    sim = Simulation(dam, device="cpu")
    assert 23_000 <= sim.particle_count <= 25_000 and dam.output.frames >= 150


@pytest.mark.parametrize("variant", ["method", "conventional"])
def test_stream_emits_removes_and_keeps_the_count_bounded(variant):
    over = ["particles.spacing=0.025", "output.frames=40"] + (CONVENTIONAL if variant == "conventional" else [])
    scene = load_scene(SCENES / "stream.toml", over)
    sim = Simulation(scene, device="cpu")
    em = scene.emitters[0]
    ids_seen = {}
    counts = []
    for _ in range(scene.output.frames):
        sim.advance_frame()
        f = sim.frame()
        counts.append(f.particle_count)
        # emitted minus removed equals present, and the emitted total follows the emission schedule
        assert f.particle_count == sim.sources.emitted - sim.sources.removed
        assert sim.sources.emitted == emitted_by(em, scene.particles.spacing, f.time - 1e-9) or sim.sources.emitted == emitted_by(em, scene.particles.spacing, f.time)
        ids = f.point_data["id"]
        assert len(np.unique(ids)) == len(ids)
        # an id, once given, stays with its particle: positions move continuously (at most 0.2 m per frame;
        # the particles are re-sorted by cell every frame, so the sampled subset changes)
        for i, x in zip(ids[::37], f.positions[::37]):
            if i in ids_seen:
                seen_at, seen_x = ids_seen[i]
                assert np.linalg.norm(x - seen_x) < 0.2 * (f.index - seen_at)
            ids_seen[i] = (f.index, x)
        assert np.isfinite(f.positions).all()
    assert sim.sources.removed > 0  # water reached the outflow face
    assert max(counts) < sim.state.capacity
    assert counts[-1] < sim.sources.emitted


def _cli_run(tmp_path, scene, *overrides):
    import subprocess
    import sys

    repo = SCENES.parent
    out = tmp_path / scene
    cmd = [sys.executable, "-m", "turbsph.pipelines.cli", "run", str(SCENES / f"{scene}.toml"), "--out", str(out), "--device", "cpu", "--quiet"]
    for o in overrides:
        cmd += ["--set", o]
    proc = subprocess.run(cmd, cwd=repo, env={"PYTHONPATH": str(repo), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=900)
    return proc, out


@pytest.mark.parametrize("scene, spacing, max_dt", [("stream", 0.035, None), ("dam_break", 0.05, 4e-3), ("dam_break_sphere", 0.05, 4e-3)])
def test_scene_runs_to_its_last_figure_frame_at_reduced_resolution(tmp_path, scene, spacing, max_dt):
    """Each scene through the CLI to its last figure frame (every figure frame finite, with vorticity).

    Shrunk, to keep the suite short (same frames, same checks):
    - the stream runs at 3.5 cm (was 2.5 cm): about a third of the particles (its disk emitter is still
      over 4 spacings across), the same 177 frames, emission and outflow; 85 s -> about 40 s;
    - the dam breaks at 5 cm cap the step at 4 ms (``solver.max_dt``, 2 ms in the scenes, which are set for
      2 cm; the cap scaled with the spacing would be 5 ms); CFL, the acceleration limit and the viscous limit
      still shorten any step they need to: about a third fewer steps, 60 s -> about 40 s and 54 s -> about 35 s.
    """
    import json

    from turbsph.vtk_io import read_series

    last = max(FIGURE_FRAMES[scene])
    overrides = [f"particles.spacing={spacing}", f"output.frames={last}"] + ([f"solver.max_dt={max_dt}"] if max_dt else [])
    proc, out = _cli_run(tmp_path, scene, *overrides)
    assert proc.returncode == 0, proc.stderr[-2000:]
    series = read_series(out / f"{scene}.pvd")
    assert len(series) == last + 1
    for f in FIGURE_FRAMES[scene]:
        a = series.arrays(f)
        assert np.isfinite(a["velocity"]).all() and "vorticity_normal_magnitude" in a
    rec = json.loads((out / "run.json").read_text())
    assert rec["frames_written"] == last + 1
    if scene == "dam_break_sphere":  # the surge reached the sphere and went around it: water beyond it, none inside
        x = series.arrays(100)["points"]
        assert (x[:, 0] > 1.05).sum() > 0.05 * len(x)
        assert (np.linalg.norm(x - [0.9, 0.12, 0.3], axis=1) < 0.12 - 0.5 * spacing).sum() == 0
    if scene == "stream":
        fd = series.field_data(last)
        assert fd["emitted"] - fd["removed"] == len(series.arrays(last)["points"])
        assert fd["removed"] > 0
