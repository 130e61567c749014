"""SPHERIC test 2 (pipelines/bench/spheric.py, sample_scenes/spheric_test2.toml, the bench accuracy case).

Known answers for the estimators on synthetic particle sets (a flat layer, a column with spray above a gap,
a hydrostatic pressure field), the comparison against the experiment on the experiment itself, the scene's
geometry, and one end-to-end smoke run of the bench case at a very coarse spacing (0.3 s simulated, a few
seconds on one CPU core).
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np
import pytest

from turbsph.pipelines.bench import accuracy as ba
from turbsph.pipelines.bench import spheric as sp
from turbsph.pipelines.bench.common import sample_scene
from turbsph.solver.scene import CONVENTIONAL_OVERRIDES, load_scene

RHO0, G = 1000.0, 9.81


def _layer(height: float, d: float, *, x=(1.3, 1.6), z=(0.35, 0.65), jitter: float = 0.0, seed: int = 0) -> np.ndarray:
    """A block of water on the floor: lattice sites at (k + 1/2) d below ``height``, optionally jittered."""
    xs = np.arange(x[0] + 0.5 * d, x[1], d)
    ys = np.arange(0.5 * d, height, d)
    zs = np.arange(z[0] + 0.5 * d, z[1], d)
    p = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    if jitter:
        p = p + np.random.default_rng(seed).uniform(-jitter * d, jitter * d, p.shape)
    return p


# ------------------------------------------------------------------ water level


@pytest.mark.parametrize("d", [0.02, 0.03, 0.04])
@pytest.mark.parametrize("height", [0.12, 0.3, 0.55])
def test_flat_layer_level_is_its_height(d, height):
    """A flat layer of n = round(height / d) lattice layers reads n d (two-sided: within a quarter spacing), jittered too.

    Broken on purpose: leaving out the + d/2 (the level at the top particle's centre) made every case fail (d/2 low).
    """
    n = round(height / d)
    expected = n * d
    for jitter in (0.0, 0.15):
        p = _layer(n * d, d, jitter=jitter)
        level = sp.water_level(p, 1.456, 0.5, d)
        assert abs(level - expected) <= 0.25 * d, (d, height, jitter, level, expected)


def test_spray_above_a_gap_and_water_off_the_line_do_not_count():
    """A 0.2 m column with droplets above an empty bin, and a higher column 3 d to the side, still reads 0.2 m.

    Broken on purpose: taking the highest particle within the radius (no stop at the first empty bin) read
    the spray's 0.35 m + d/2 and failed; a radius of 4 d (instead of 2 d) read the side column's 0.4 m.
    """
    d = 0.02
    water = _layer(0.2, d, x=(1.40, 1.52), z=(0.44, 0.56))
    spray = np.array([[1.456, 0.2 + 2.5 * d, 0.5], [1.466, 0.35, 0.51]])  # bin 12 (just above 0.2 m = 10 d) is empty
    side = _layer(0.4, d, x=(1.456 + 3 * d - 0.5 * d, 1.456 + 3.5 * d), z=(0.49, 0.51))
    p = np.concatenate([water, spray, side])
    level = sp.water_level(p, 1.456, 0.5, d)
    assert 0.2 - 0.25 * d <= level <= 0.2 + 0.25 * d, level
    # the spray touches the column (no empty bin between): then it is water and counts
    touching = np.array([[1.456, 0.2 + 0.4 * d, 0.5]])
    assert sp.water_level(np.concatenate([water, touching]), 1.456, 0.5, d) == pytest.approx(0.2 + 0.4 * d + 0.5 * d)


def test_dry_gauge_reads_zero():
    d = 0.03
    assert sp.water_level(np.zeros((0, 3)), 1.0, 0.5, d) == 0.0
    far = _layer(0.3, d, x=(2.0, 3.2))
    assert sp.water_level(far, 1.0, 0.5, d) == 0.0
    floating = np.array([[1.0, 0.2, 0.5], [1.0, 0.22, 0.5]])  # a blob with no water below it: first bin empty
    assert sp.water_level(floating, 1.0, 0.5, d) == 0.0


# ------------------------------------------------------------------ P1


def test_probe_pressure_of_a_hydrostatic_field():
    """Water 0.3 m deep in front of the box face, p = rho0 g (0.3 - y): P1 at 0.021 m reads rho0 g (0.3 - 0.021) within 0.2 %.

    Fluid behind the face (inside the box, absurd pressure) must not count. Broken on purpose: dropping the
    in-front-of-the-face test read 501 kPa and failed; a plain mean over the half-sphere instead of the
    kernel weights read 2,747 Pa (0.36 % high, next to the floor at d = 10 mm) and failed the 0.2 % bound.
    """
    face = sp.P1_POINT[0]
    for d in (0.01, 0.015):
        H = 2.0 * d
        water = _layer(0.3, d, x=(face, face + 0.2), z=(0.3, 0.7))
        p = RHO0 * G * (0.3 - water[:, 1])
        inside = _layer(0.15, d, x=(face - 0.1, face), z=(0.3, 0.7))
        x = np.concatenate([water, inside])
        pressure = np.concatenate([p, np.full(len(inside), 1.0e6)])
        expected = RHO0 * G * (0.3 - sp.P1_POINT[1])
        got = sp.probe_pressure(x, pressure, sp.P1_POINT, H)
        assert abs(got / expected - 1.0) < 2e-3, (d, got, expected)
    assert sp.probe_pressure(np.zeros((0, 3)), np.zeros(0), sp.P1_POINT, 0.06) == 0.0
    # the kernel weights matter near the floor at d = 10 mm: the plain mean of the same half-sphere is biased
    d, H = 0.01, 0.02
    water = _layer(0.3, d, x=(face, face + 0.2), z=(0.3, 0.7))
    r = np.linalg.norm(water - np.asarray(sp.P1_POINT), axis=1)
    sel = r < H
    plain = float((RHO0 * G * (0.3 - water[sel, 1])).mean())
    weighted = sp.probe_pressure(water, RHO0 * G * (0.3 - water[:, 1]), sp.P1_POINT, H)
    assert abs(weighted - RHO0 * G * (0.3 - 0.021)) < abs(plain - RHO0 * G * (0.3 - 0.021))


def test_kernel_matches_the_solver_normalisation():
    """The numpy cubic spline integrates to 1 in 3D (the solver's 8 / (pi H^3) normalisation)."""
    H = 0.05
    r = np.linspace(0, H, 20001)
    integral = np.trapezoid(4 * np.pi * r**2 * sp.cubic_w(r, H), r)
    assert integral == pytest.approx(1.0, abs=1e-4)


# ------------------------------------------------------------------ arrival and the comparison


def test_arrival_time_interpolates_the_crossing():
    t = np.arange(0.0, 1.0, 0.01)
    h = np.clip((t - 0.3) * 0.5, 0, None)  # crosses 0.05 m at t = 0.4
    assert sp.arrival_time(t, h) == pytest.approx(0.4, abs=1e-9)
    assert sp.arrival_time(t, np.zeros_like(t)) is None
    assert sp.arrival_time(t, np.full_like(t, 0.5)) == 0.0


def test_reference_columns_are_in_the_readme_order():
    """H1..H3 start dry and are reached in downstream order; H4 (reservoir) starts at 0.55 m; P1's impact ~0.4 s."""
    ref = sp.load_reference()
    assert len(ref["times"]) == 7395
    assert ref["H4"][0] == pytest.approx(0.55, abs=0.01)
    arrivals = [sp.arrival_time(ref["times"], ref[g]) for g in sp.DOWNSTREAM]
    assert arrivals == sorted(arrivals)
    assert arrivals[0] == pytest.approx(0.250, abs=0.002) and arrivals[2] == pytest.approx(0.933, abs=0.002)
    k = int(np.argmax(ref["p1"]))
    assert 0.40 < ref["times"][k] < 0.43 and 10_000 < ref["p1"][k] < 12_000


def _experiment_sampled(dt: float = 0.01, t_end: float = 2.5) -> dict:
    ref = sp.load_reference()
    t = np.arange(0.0, t_end + 1e-9, dt)
    series = {"times": t.tolist(), "p1": np.interp(t, ref["times"], ref["p1"]).tolist()}
    for g in sp.GAUGES:
        series[f"level_{g}"] = np.interp(t, ref["times"], ref[g]).tolist()
    return series


def test_compare_gives_known_errors():
    """The experiment against itself: zero gauge and arrival errors; levels 5.5 cm high: 10 % error on every gauge.

    Broken on purpose: normalising by the tank height (1 m) instead of 0.55 m read 5.5 % and failed.
    """
    series = _experiment_sampled()
    m = sp.compare(series)
    assert m["gauge_error_mean"] < 1e-3
    for g in sp.DOWNSTREAM:
        assert abs(m[f"arrival_error_{g}"]) < 5e-3, g  # half the 10 ms sampling interval
    assert abs(m["p1_peak_time_error"]) < 0.01 and -0.3 < m["p1_peak_error"] <= 0.0  # 10 ms samples can miss the raw peak
    shifted = dict(series, **{f"level_{g}": (np.asarray(series[f"level_{g}"]) + 0.055).tolist() for g in sp.GAUGES})
    m2 = sp.compare(shifted)
    for g in sp.GAUGES:
        assert m2[f"gauge_error_{g}"] == pytest.approx(0.10, abs=1e-9)
    late = dict(series, times=(np.asarray(series["times"]) + 0.05).tolist())  # every series 50 ms late
    m3 = sp.compare(late)
    for g in sp.DOWNSTREAM:
        assert m3[f"arrival_error_{g}"] == pytest.approx(0.05, abs=5e-3), g


# ------------------------------------------------------------------ the scene and the case's plan


def test_scene_geometry():
    scene = load_scene(sample_scene(sp.SCENE))
    assert scene.domain.hi == pytest.approx((3.22, 1.0, 1.0)) and scene.domain.lo == pytest.approx((0, 0, 0))
    (block,) = scene.fluid_blocks
    assert block.hi[0] - block.lo[0] == pytest.approx(1.228) and block.hi[1] == pytest.approx(0.55) and block.hi[0] == pytest.approx(3.22)
    (box,) = scene.obstacles
    assert box.shape == "box" and box.lo == pytest.approx(sp.BOX_LO) and box.hi == pytest.approx(sp.BOX_HI)
    assert box.hi[0] - box.lo[0] == pytest.approx(0.161) and box.hi[2] - box.lo[2] == pytest.approx(0.403)
    assert (box.lo[2] + box.hi[2]) / 2 == pytest.approx(0.5) and box.lo[0] == pytest.approx(0.6635)
    assert sp.P1_POINT[0] == pytest.approx(box.hi[0])
    assert block.lo[0] - sp.GAUGES["H1"] == pytest.approx(0.536) and block.lo[0] - sp.GAUGES["H2"] == pytest.approx(1.032)
    assert scene.output.frame_rate == 100.0 and scene.output.frames / scene.output.frame_rate == pytest.approx(6.0)


def test_plan_method_is_the_scene_and_conventional_is_its_twin():
    """The case's 'method' configuration resolves to the scene file's turbulence settings, 'conventional' to --conventional."""
    case = ba.CASES["spheric_test2"]
    cpu, gpu = case.configs(False, "cpu"), case.configs(False, "cuda")
    assert sorted({c.level for c in cpu}) == [0.03, 0.04] and sorted({c.level for c in gpu}) == [0.02, 0.03, 0.04]
    assert len(case.configs(True, "cpu")) == 1
    path = sample_scene(sp.SCENE)
    default, conventional = load_scene(path).turbulence, load_scene(path, list(CONVENTIONAL_OVERRIDES)).turbulence
    for cfg in cpu[:2]:
        resolved = load_scene(path, [*CONVENTIONAL_OVERRIDES, *cfg.overrides()]).turbulence
        assert resolved == (default if cfg.turbulence == "on" else conventional), cfg


# ------------------------------------------------------------------ end to end


def test_bench_case_smoke(tmp_path, monkeypatch):
    """The case runs end to end at d = 80 mm (1,080 particles) to t = 0.3 s and writes its records.

    At t = 0: the reservoir gauge reads 0.55 m within one spacing, the others 0; no water in the box at any
    sample; the reservoir has started to drain by 0.3 s (experiment: 0.486 m) and the front has not yet
    reached the box (P1 dry: the experiment's impact is at 0.39 s).
    """
    d = 0.08
    monkeypatch.setattr(sp, "QUICK_T_END", 0.3)
    plan = [ba.Config(d, "pcisph"), ba.Config(d, "pcisph", hermite=True, turbulence="on", group="method+turb")]
    monkeypatch.setitem(ba.CASES, "spheric_test2", dataclasses.replace(ba.CASES["spheric_test2"], device_plan=lambda q, dev: plan))
    logs: list[str] = []
    args = ba.add_arguments(argparse.ArgumentParser()).parse_args(["--quick", "--cases", "spheric_test2", "--out", str(tmp_path)])
    assert ba.run(args, log=logs.append) == 0, logs
    data = json.loads((tmp_path / "accuracy.json").read_text())
    runs = data["cases"]["spheric_test2"]["runs"]
    assert [r["config"]["turbulence"] for r in runs] == ["off", "on"]
    for r in runs:
        assert r["status"] == "ok", r["message"]
        s, m = r["series"], r["metrics"]
        assert len(s["times"]) == 31 and s["times"][-1] == pytest.approx(0.3, abs=1e-6)
        assert abs(s["level_H4"][0] - 0.55) <= d
        assert s["level_H1"][0] == s["level_H2"][0] == s["level_H3"][0] == 0.0
        assert 0.3 < s["level_H4"][-1] < s["level_H4"][0] - 0.5 * d
        assert max(s["level_H3"]) == 0.0 and max(s["p1"]) == 0.0
        assert m["inside_box_max"] == 0 and m["outside_tank_max"] == 0
        assert r["particles"] == 1080 and r["steps"] > 0
        assert 0.0 <= r["error"] < 0.2 and m["gauge_error_H4"] < 0.2
    assert "SPHERIC test 2" in (tmp_path / "accuracy.md").read_text()
    assert (tmp_path / "spheric_gauges.png").stat().st_size > 20_000
