"""The speed, frames, Poisson-disk and long-run benchmark verbs, run as a user runs them (small sizes, CPU).

They are instruments, not timings: the checks are the table and JSON they promise, their known
relations (steps x particles / seconds = particle-steps/s, a conventional row has no turbulence passes),
a non-zero exit when a case fails, help text for every option, and one-line errors for bad input.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from test_cli import QUICK, assert_bad_input, cli_env, run_cli


def test_bench_speed_writes_rows_that_add_up(tmp_path):
    out = tmp_path / "speed.json"
    proc = run_cli("bench", "speed", "--device", "cpu", "--sizes", "3k", "--warmup-steps", "2", "--batch", "2",
                   "--min-seconds", "0.05", "--profile", "--json", out, "--markdown", tmp_path / "speed.md", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert {"cpu", "logical_cpus", "warp", "device_name"} <= set(data["hardware"]) and data["hardware"]["device"] == "cpu"
    rows = data["rows"]
    assert [r["variant"] for r in rows] == ["conventional", "method"]
    for r in rows:
        assert abs(r["fluid_particles"] - 3000) <= 300 and r["steps"] >= 2
        assert abs(r["particle_steps_per_second"] - r["steps"] * r["fluid_particles"] / r["wall_seconds"]) < 1e-6 * r["particle_steps_per_second"]
        assert r["bytes_per_particle"] > 0 and r["frame_sync_ms"] > 0 and r["snapshot_call_ms"] > 0 and r["snapshot_stall_ms"] >= 0
    conventional, method = rows
    assert not any("vorticity" in k for k in conventional["pass_ms_per_step"])
    assert {"vorticity large (instant kernels)", "vorticity small: 2H filter (SSV)", "neighbour walk: viscosity at t, SPH curl, div tau",
            "vorticity evolution (Eq. 12)", "vorticity confinement (Eq. 6)"} <= set(method["pass_ms_per_step"])
    assert "| conventional | host |" in (tmp_path / "speed.md").read_text()


def test_bench_speed_refuses_a_bad_size():
    assert_bad_input(run_cli("bench", "speed", "--device", "cpu", "--sizes", "lots"), "--sizes", "lots")
    assert_bad_input(run_cli("bench", "speed", "--device", "cpu", "--settle-frames", "-1"), "--settle-frames")
    assert_bad_input(run_cli("bench", "speed", "--device", "cpu", "--block-dim", "33"), "--block-dim", "33")


def test_bench_speed_settles_the_flow_before_timing(tmp_path):
    out = tmp_path / "speed.json"
    proc = run_cli("bench", "speed", "--device", "cpu", "--sizes", "3k", "--variants", "conventional", "--settle-frames", "2",
                   "--warmup-steps", "2", "--batch", "2", "--min-seconds", "0.05", "--json", out, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (row,) = json.loads(out.read_text())["rows"]
    assert row["settle_frames"] == 2 and row["sort_every"] == 1
    assert row["simulated_seconds"] > 2 / 50  # past two frames of the quick dam break (50 frames/s) before timing


def test_bench_poisson_rows(tmp_path):
    out = tmp_path / "poisson.json"
    proc = run_cli("bench", "poisson", "--device", "cpu", "--sizes", "3k,6k", "--repeats", "1", "--json", out, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = json.loads(out.read_text())["rows"]
    assert len(rows) == 2 and rows[1]["particles"] > rows[0]["particles"]
    assert all(r["kernels"] > 0 and r["seconds"] > 0 for r in rows)
    assert "cost ratio" in proc.stdout


def test_bench_long_run_records_every_frame(tmp_path):
    out = tmp_path / "long.json"
    proc = run_cli("bench", "long-run", QUICK, "--device", "cpu", "--steps", "40", "--json", out, "--plot", tmp_path / "long.png", timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(out.read_text())
    assert r["outcome"] == "completed" and r["steps"] >= 40
    assert len(r["records"]) == r["frames"] + 1 and r["records"][0]["steps"] == 0
    assert all(rec["kinetic_energy"] >= 0 and rec["particles"] == 3360 for rec in r["records"])
    from turbsph.solver.scene import load_scene

    domain = load_scene(QUICK).domain
    for rec in r["records"]:  # the largest compression is located: a particle id and a position in the tank
        assert 0 <= rec["max_density_id"] < 3360
        assert all(lo - 1e-3 <= v <= hi + 1e-3 for v, lo, hi in zip(rec["max_density_position"], domain.lo, domain.hi))
    assert (tmp_path / "long.png").stat().st_size > 10_000


def test_bench_long_run_refuses_zero_steps():
    assert_bad_input(run_cli("bench", "long-run", QUICK, "--device", "cpu", "--steps", "0"), "--steps")


def test_bench_speed_exits_3_when_a_size_fails(tmp_path):
    """A size that cannot run (5 billion particles: the memory pre-check refuses it) is a table row and exit 3; the
    other sizes are kept. Broken on purpose: ``run_sweep`` returning 0 made this fail."""
    out = tmp_path / "speed.json"
    proc = run_cli("bench", "speed", "--device", "cpu", "--sizes", "3k,5000M", "--variants", "conventional", "--warmup-steps", "1",
                   "--batch", "1", "--min-seconds", "0.01", "--json", out, timeout=300)
    assert proc.returncode == 3, proc.stderr[-2000:]
    ok, failed = json.loads(out.read_text())["rows"]
    assert ok["fluid_particles"] > 0 and "memory" in failed["error"]
    assert "failed: the scene needs about" in proc.stdout


def test_bench_frames_times_the_table1_pair(tmp_path):
    """``bench frames --variants conventional,method``: one JSON line per variant and the Table 1 row beside the paper's.
    Broken on purpose: dropping the conventional overrides (both runs with the method) made this fail."""
    from turbsph.solver.scene import CONVENTIONAL_OVERRIDES

    out = tmp_path / "frames.jsonl"
    proc = run_cli("bench", "frames", QUICK, "--device", "cpu", "--variants", "conventional,method", "--frames", "1", "--warmup", "0",
                   "--json", out, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    conventional, method = (json.loads(line) for line in out.read_text().splitlines())
    assert (conventional["variant"], method["variant"]) == ("conventional", "method")
    assert conventional["frames"] == 1 and conventional["steps"] > 0 and conventional["hardware"]["device"] == "cpu"
    assert set(CONVENTIONAL_OVERRIDES) <= set(conventional["overrides"]) and not set(CONVENTIONAL_OVERRIDES) & set(method["overrides"])
    assert "| scene | particles | device | SPH method | our method |" in proc.stdout


def _bench_parsers() -> dict:
    from turbsph.pipelines.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    bench = sub.choices["bench"]
    return next(a for a in bench._actions if isinstance(a, argparse._SubParsersAction)).choices


def test_every_bench_option_has_help():
    """Every option and argument of every ``turbsph bench`` subcommand says what it is.
    Broken on purpose: removing the help of ``bench poisson --repeats`` made this fail."""
    from turbsph.pipelines.bench import COMMANDS

    parsers = _bench_parsers()
    assert set(parsers) == set(COMMANDS)
    missing = [f"{name} {a.option_strings or a.dest}" for name, p in parsers.items() for a in p._actions
               if not isinstance(a, argparse._HelpAction) and not (a.help or "").strip()]
    assert missing == []


def test_bench_runs_outside_the_repository_without_warp_noise(tmp_path):
    """From a folder without sample_scenes/, the default scene resolves to the installed one; Warp prints no banner.
    Broken on purpose: ``scene_argument`` without the installed fallback made this fail ("scene file not found")."""
    proc = subprocess.run([sys.executable, "-m", "turbsph.pipelines.cli", "bench", "poisson", "--device", "cpu", "--sizes", "3k", "--repeats", "1"],
                          cwd=tmp_path, env=cli_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "| 3,000 |" in proc.stdout
    assert "Warp " not in proc.stderr and "Module " not in proc.stderr, proc.stderr[-2000:]
    assert_bad_input(run_cli("bench", "poisson", "--device", "cpu", "--scene", tmp_path / "nope.toml"), "scene file not found", "nope.toml")


def test_a_bad_scene_override_is_bad_input():
    """A ``--set`` the scene refuses is one line and exit 2 before anything runs, not a failed case or an internal error.
    Broken on purpose: without ``check_scene`` in ``long_run.run`` this failed (exit 1, "internal error: SceneError")."""
    assert_bad_input(run_cli("bench", "long-run", QUICK, "--device", "cpu", "--set", "solver.method=x"), "solver.method")
    assert_bad_input(run_cli("bench", "speed", "--device", "cpu", "--sizes", "3k", "--set", "solver.cfl=5"), "solver.cfl")
    assert_bad_input(run_cli("bench", "accuracy", "--device", "gpu"), "--device")
