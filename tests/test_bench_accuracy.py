"""The accuracy benchmark (pipelines/bench/accuracy.py) and the Poiseuille case against its analytic solution.

The full sweeps are run by hand (docs/benchmarks/cpu/accuracy/README.md); here a ``--quick`` run of two cheap
cases must write valid JSON, a Markdown table and non-blank plots, and the Poiseuille start-up must match
the series solution within a stated tolerance. Together about 15 s on one CPU core.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from turbsph.pipelines import validation as v
from turbsph.pipelines.bench import accuracy as ba
from turbsph.pipelines.errors import CliError

RUN_KEYS = {"label", "config", "overrides", "status", "error", "message", "wall_seconds", "cpu_seconds", "steps", "frames", "particles", "metrics", "series"}
CONFIG_KEYS = {"level", "method", "hermite", "turbulence", "cfl", "support_factor", "group"}


def _non_blank_png(path) -> None:
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    rgb = img[..., :3]
    assert float(rgb.std()) > 0.02, "the plot is a flat image"
    assert float((rgb.mean(axis=2) < 0.9).mean()) > 0.01, "the plot has (almost) nothing drawn on it"


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench_accuracy")
    logs: list[str] = []
    args = ba.add_arguments(__import__("argparse").ArgumentParser()).parse_args(["--quick", "--cases", "poiseuille,surge_front", "--out", str(out)])
    rc = ba.run(args, log=logs.append)
    return rc, out, logs


def test_quick_run_writes_json_table_and_plots(quick_run):
    rc, out, logs = quick_run
    assert rc == 0, logs
    data = json.loads((out / "accuracy.json").read_text())
    assert data["schema"] == ba.SCHEMA
    assert data["quick"] is True and data["device"] == "cpu"
    assert {"cpu", "logical_cpus", "warp", "threads"} <= set(data["hardware"])
    assert list(data["cases"]) == ["poiseuille", "surge_front"]
    for name, case in data["cases"].items():
        assert {"title", "reference", "error_key", "error_label", "runs"} <= set(case)
        assert case["error_key"] == ba.CASES[name].error_key
        assert case["runs"], name
        for r in case["runs"]:
            assert RUN_KEYS <= set(r), set(RUN_KEYS) - set(r)
            assert CONFIG_KEYS <= set(r["config"])
            assert r["status"] == "ok", r["message"]
            assert math.isfinite(r["error"]) and r["error"] >= 0
            assert r["wall_seconds"] > 0 and r["cpu_seconds"] > 0 and r["steps"] > 0 and r["particles"] > 0
    table = (out / "accuracy.md").read_text()
    assert table.count("| configuration |") == 2 and "Poiseuille" in table
    _non_blank_png(out / "accuracy_pareto.png")
    _non_blank_png(out / "poiseuille_profile.png")


def test_replot_and_bad_case(quick_run, tmp_path):
    rc, out, _ = quick_run
    assert rc == 0
    (out / "accuracy_pareto.png").unlink()
    parse = lambda argv: ba.add_arguments(__import__("argparse").ArgumentParser()).parse_args(argv)  # noqa: E731
    assert ba.run(parse(["--replot", "--out", str(out)]), log=lambda s: None) == 0
    _non_blank_png(out / "accuracy_pareto.png")
    with pytest.raises(CliError, match="unknown case nonsense") as bad:
        ba.run(parse(["--cases", "nonsense", "--out", str(tmp_path)]), log=lambda s: None)
    assert bad.value.code == 2
    with pytest.raises(CliError, match="not found") as missing:
        ba.run(parse(["--replot", "--out", str(tmp_path / "empty")]), log=lambda s: None)
    assert missing.value.code == 2


def test_a_failed_configuration_is_a_non_zero_exit(tmp_path, monkeypatch):
    """A configuration that fails (here: its scene file is missing, as outside an installed tree) exits 3; unstable ones exit 0.

    Broken on purpose: ``run`` returning ``exit_status(0)`` regardless of ``failed_runs`` made this fail (rc 0).
    """
    monkeypatch.setattr(v, "sample_scene", lambda name: tmp_path / "no_scenes_here" / name)
    logs: list[str] = []
    args = ba.add_arguments(__import__("argparse").ArgumentParser()).parse_args(["--quick", "--cases", "surge_front", "--out", str(tmp_path)])
    assert ba.run(args, log=logs.append) == 3
    (run,) = json.loads((tmp_path / "accuracy.json").read_text())["cases"]["surge_front"]["runs"]
    assert run["status"] == "failed" and "scene file not found" in run["message"]
    assert any(line.startswith("failed: surge_front") for line in logs)
    unstable = {"cases": {"c": {"runs": [{"status": "unstable", "label": "x", "message": "m"}]}}}
    assert ba.failed_runs(unstable) == [], "an unstable configuration is a result, not a failure"


def test_pareto_front():
    pts = [(1.0, 0.5), (2.0, 0.6), (3.0, 0.2), (0.5, 0.9), (4.0, 0.2)]
    assert ba.pareto_front(pts) == [3, 0, 2]


def test_poiseuille_series_solution():
    y = np.linspace(-0.5, 0.5, 41)
    kw = dict(force=0.4, nu=0.05, half_width=0.5)
    assert np.abs(v.poiseuille_profile(y, 0.0, **kw)).max() < 2e-3  # starts from rest (series truncated at 200 terms)
    steady = v.poiseuille_profile(y, math.inf, **kw)
    assert steady.max() == pytest.approx(1.0) and abs(steady[0]) < 1e-12
    late = v.poiseuille_profile(y, 50.0, **kw)  # 10 D^2/nu: steady to 1e-10
    assert np.allclose(late, steady, atol=1e-9)
    mid = v.poiseuille_profile(np.array([0.0]), 2.5, **kw)[0]
    assert 0.69 < mid < 0.71  # centre speed at t = 0.5 D^2/nu: 0.6995 of the steady peak


def test_poiseuille_start_up_matches_the_series_solution():
    """WCSPH, 20 layers across the channel (d = 0.05 m, Re 20), t = 0.5 D^2/nu, against the series solution.

    Measured 2026-12-17 (CPU, Wendland C2, docs/benchmarks/cpu/viscosity_check_wendland.json): L2 relative profile
    error 0.0022, centre speed -0.07 %, cross-flow rms 0.03 % of U (40 layers: 0.00094, -0.15 %). Target (accurate core): L2 <= 3 % at 20 layers. Bounds: 0.001 < L2 < 0.03,
    |centre speed error| < 0.025. Seen failing on purpose: the wall particles' velocity held at zero
    (``boundary.wall_velocity = "zero"``, the fluid slips half a spacing: L2 0.091, centre +4.2 %), and Monaghan's
    2(d+2) nu (u_ij . x_ij) viscosity in place of Morris's (0.70 nu in shear on the lattice: L2 0.104, +9.7 %), and the
    viscosity's shear moment left out (Wendland C2 then gives 0.922 nu: L2 0.041, +3.7 %, cpu/kernel_density_laminar_balanced.json).
    """
    r = v.run_poiseuille()
    print({k: x for k, x in r.items() if not isinstance(x, list)})
    assert r["t_end_viscous"] == pytest.approx(0.5)
    assert r["particles"] == 600
    assert 0.001 < r["l2_end"] < 0.03
    assert abs(r["umax_error_end"]) < 0.025
    assert r["cross_flow"] < 0.01
    prof = np.array(r["profile_u"])
    assert len(prof) == 20
    assert np.allclose(prof, prof[::-1], atol=0.02 * prof.max())  # symmetric about the centre line
    half = prof[:10]
    assert (np.diff(half) > 0).all()  # rises monotonically from the wall to the centre


METHOD = ["turbulence.hermite=true", "turbulence.epsilon=0.1", "turbulence.normal.k=1.0", "turbulence.small.k=0.05", "turbulence.large.k=0.5"]


def test_poiseuille_with_the_full_method_stays_within_two_points_of_conventional():
    """The dam break's method (Hermite u_t, all three scales, epsilon 0.1) on the 20-layer Poiseuille start-up: Eq. 6 on
    vortex cores (the default) leaves a plane shear alone. Measured 2026-12-17 (CPU, docs/benchmarks/cpu/method_laminar.json):
    L2 0.0019 against the conventional 0.0022. Target (method issue): within 2 points of conventional. Bounds:
    0.001 < L2 < 0.0242, |centre speed error| < 0.02. Seen failing on purpose: ``turbulence.confine="everywhere"`` (Eq. 6
    as the paper writes it: N x omega along the channel, L2 0.234, centre +17 %)."""
    r = v.run_poiseuille(METHOD)
    print({k: x for k, x in r.items() if not isinstance(x, list)})
    assert r["particles"] == 600
    assert 0.001 < r["l2_end"] < 0.0242
    assert abs(r["umax_error_end"]) < 0.02
    assert r["cross_flow"] < 0.01


def test_bare_sph_viscosity_shear_moment_on_the_lattice():
    """Morris's operator (forces.py) before the solver divides by this moment, on the rest lattice for u_x = y^2: 0.992
    of nu for the cubic spline at H = 2d, 0.973 at H = 3d (the 0.01 H^2 softening), 0.922 for Wendland C2 at H = 2d;
    Monaghan's 2(d+2) nu (u_ij . x_ij) form, which it replaced, gives 0.70 (fails). The solver's applied viscosity is
    tests/test_sph_kernel.py's shear wave."""
    from turbsph.solver.kernels import shear_viscosity_moment

    assert 0.98 < shear_viscosity_moment(1.0, 2.0, "cubic_spline") < 1.0
    assert 0.96 < shear_viscosity_moment(1.0, 3.0, "cubic_spline") < 0.98
    assert 0.915 < shear_viscosity_moment(1.0, 2.0, "wendland_c2") < 0.93


def test_levels_select_configurations(tmp_path):
    """``--levels`` keeps the configurations at those levels; a level no configuration has is a one-line error (exit 2)."""
    parse = lambda argv: ba.add_arguments(__import__("argparse").ArgumentParser()).parse_args(argv)  # noqa: E731
    with pytest.raises(CliError, match="no configuration of spheric_test2 is at these levels") as bad:
        ba.run(parse(["--cases", "spheric_test2", "--levels", "0.5", "--out", str(tmp_path)]), log=lambda s: None)
    assert bad.value.code == 2
    with pytest.raises(CliError, match="--levels 'fine'"):
        ba.run(parse(["--cases", "spheric_test2", "--levels", "fine", "--out", str(tmp_path)]), log=lambda s: None)
    seen = []
    case = ba.dataclasses.replace(ba.CASES["surge_front"], run=lambda cfg, quick, device: seen.append(cfg.level) or {"ko1996": 0.1, "wall_seconds": 1.0, "cpu_seconds": 1.0, "steps": 1, "particles": 1})
    result = ba.run_case(case, quick=False, device="cpu", log=lambda s: None, levels=[0.01])
    assert seen and set(seen) == {0.01} and len(result["runs"]) == len(seen)
