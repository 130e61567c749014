"""``turbsph bench speed``'s neighbourhood columns and ``--spacings`` (pipelines/bench/speed.py), on the SPHERIC scene.

Throughput itself is measured by the benchmark (a table and JSON), never asserted here; these check that the
reported neighbour counts are the lists' true lengths and that the derived rates add up.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_cli import assert_bad_input, run_cli

from turbsph.pipelines.bench import speed
from turbsph.pipelines.bench.common import sample_scene
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

SCENE = sample_scene("spheric_test2.toml")


def _brute_force(points: np.ndarray, sources: np.ndarray, radius: float) -> float:
    total = 0
    for chunk in np.array_split(points, max(1, len(points) // 256)):
        d2 = ((chunk[:, None, :] - sources[None, :, :]) ** 2).sum(-1)
        total += int((d2 < radius * radius).sum())
    return total / len(points)


def test_neighbor_counts_are_the_lists_lengths():
    """Fresh Simulation (lists built on the initial lattice): the mean list lengths equal a brute-force count of the
    points within H, the particle itself included. H = 2.1 d, so no lattice neighbour sits at exactly H (at
    H = 2 d six do, and float rounding decides them); the bracket H (1 -+ 1e-4) then is one number.

    Broken on purpose: the fluid count minus one (self excluded) failed by one neighbour; the boundary count
    scaled by 0.9 failed too.
    """
    scene = load_scene(SCENE, ["particles.spacing=0.08", "particles.support_factor=2.1"])
    sim = Simulation(scene, device="cpu")
    x = sim.frame().positions.astype(np.float64)
    H = sim.model.support
    got = speed.neighbor_counts(sim)
    lo, hi = _brute_force(x, x, H * (1 - 1e-4)), _brute_force(x, x, H * (1 + 1e-4))
    assert lo - 1e-9 <= got["neighbors_fluid_per_particle"] <= hi + 1e-9, (lo, got, hi)
    b = np.asarray(sim.boundary_x, dtype=np.float64)
    blo, bhi = _brute_force(x, b, H * (1 - 1e-4)), _brute_force(x, b, H * (1 + 1e-4))
    assert blo - 1e-9 <= got["neighbors_boundary_per_particle"] <= bhi + 1e-9, (blo, got, bhi)
    assert got["neighbors_boundary_per_particle"] > 1.0  # the floor and the end walls touch the block


def test_bench_speed_spacings_rows(tmp_path):
    """``--scene spheric_test2.toml --spacings 0.08``: the row runs at that spacing and its new columns add up."""
    out = tmp_path / "speed.json"
    proc = run_cli("bench", "speed", "--device", "cpu", "--scene", SCENE, "--spacings", "0.08", "--variants", "conventional",
                   "--warmup-steps", "2", "--batch", "2", "--min-seconds", "0.05", "--json", out, "--markdown", tmp_path / "speed.md",
                   timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (r,) = json.loads(out.read_text())["rows"]
    assert r["spacing"] == 0.08 and r["fluid_particles"] == 1080 and r["scene"] == "spheric_test2"
    assert r["support_radius"] == pytest.approx(0.16)
    assert 10 < r["neighbors_fluid_per_particle"] < 40 and 0 < r["neighbors_boundary_per_particle"] < 20
    pairs = (r["neighbors_fluid_per_particle"] + r["neighbors_boundary_per_particle"]) * r["particle_steps_per_second"]
    assert r["pair_interactions_per_second"] == pytest.approx(pairs, rel=1e-9)
    assert r["mean_dt"] == pytest.approx(r["timed_simulated_seconds"] / r["steps"], rel=1e-9)
    assert 0 < r["mean_dt"] <= 2.0e-3 + 1e-9  # the scene's max_dt
    assert r["wall_seconds_per_simulated_second"] == pytest.approx(r["wall_seconds"] / r["timed_simulated_seconds"], rel=1e-9)
    table = (tmp_path / "speed.md").read_text()
    assert "neighbours/particle fluid / boundary" in table and "| 80 |" in table


def test_bench_speed_refuses_bad_spacings():
    assert_bad_input(run_cli("bench", "speed", "--device", "cpu", "--spacings", "0.03,zero"), "--spacings")
    assert_bad_input(run_cli("bench", "speed", "--device", "cpu", "--spacings", "0.03,-0.01"), "--spacings")
