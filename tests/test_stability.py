"""The stability benchmark (pipelines/bench/stability.py), in a tiny version.

The quick dam break at 3 cm spacing (936 particles), a few frames per trial:
an unstable CFL must end in ``SimulationError`` whose one-line message says
what, at which step, at which time, and where (a particle position), with no
non-finite frame before it; a stable CFL must reach its last frame. Then one
tiny sweep of each kind through the benchmark's own entry point.
"""

from __future__ import annotations

import json
import re

import pytest

from turbsph.pipelines.bench import stability as bs

TINY = ("particles.spacing=0.03", 'boundary.pressure="akinci"')  # a configuration that is unstable at CFL 1: Akinci's wall term under PCISPH
FRAMES = 5
PCISPH = ('solver.method="pcisph"', "solver.max_dt=1.0", *bs.TURBULENCE_OFF, *TINY)


def test_unstable_cfl_fires_the_detector_with_a_clear_message():
    r = bs.run_trial([*PCISPH, "solver.cfl=1.0"], frames=FRAMES)
    assert r["outcome"] == "detector", r
    message = r["message"]
    assert message.startswith("simulation unstable: ") and "\n" not in message, message
    assert re.search(r"\bat step \d+\b", message), message
    assert re.search(r"\bt = [\d.e+-]+ s\b", message), message
    assert re.search(r"particle \d+ at \([-\d.e+]+, [-\d.e+]+, [-\d.e+]+\) m", message), message
    assert "solver.cfl" in message, "it says what to change"
    assert r["message_check"] == {"clear": True, "missing": []}
    assert r["frames_reached"] < FRAMES
    assert all(v == v and abs(v) < 1e30 for v in r["kinetic_energy"]), "no non-finite frame before the error"


def test_stable_cfl_completes():
    r = bs.run_trial([*PCISPH, "solver.cfl=0.5"], frames=FRAMES)
    assert r["outcome"] == "stable" and r["stable"], r
    assert r["frames_reached"] == FRAMES and r["message"] is None
    assert r["simulated_seconds"] == pytest.approx(FRAMES / 25.0, abs=1e-9)
    assert r["energy_ratio_max"] < 1.05, "a stable dam break creates no energy"


def test_message_check_names_what_is_missing():
    good = "simulation unstable: 3 particles left the domain through a wall (particle 7 at (0.1, -2, 3e-05) m) at step 12, t = 0.5 s; try a smaller solver.cfl"
    assert bs.message_check(good)["clear"]
    dt_collapse = "simulation unstable: the time step fell below solver.min_dt = 1e-07 s (speeds or accelerations exploded) at step 9, t = 0.3 s; try ..."
    assert bs.message_check(dt_collapse) == {"clear": False, "missing": ["position"]}
    assert bs.message_check(None) == {"clear": False, "missing": ["message"]}


def test_tiny_cfl_sweep_brackets_the_limit():
    s = bs.cfl_sweep("pcisph", "off", frames=FRAMES, tol=0.25, scan=0.25, extra=TINY)
    assert [t["cfl"] for t in s["trials"]] == [1.0, 0.75, 0.5], "CFL 1, then down by 0.25 to two stable values in a row"
    assert s["largest_stable_cfl"] == 0.75 and s["smallest_unstable_cfl"] == 1.0, s
    assert s["detector"]["outcome"] == "detector" and s["detector"]["message_check"]["clear"], s["detector"]
    assert s["stable_above_an_unstable_cfl"] == []
    assert s["largest_energy_consistent_cfl"] in (None, 0.5, 0.75)


def test_confinement_classes():
    base = {"outcome": "stable", "energy_ratio_max": 1.0, "total_energy": [1.0, 0.9, 0.8, 0.7]}
    assert bs.classify_confinement(base, 0.01) == "bounded"
    assert bs.classify_confinement({**base, "energy_ratio_max": 1.2, "total_energy": [1.0, 1.2, 1.1, 1.0]}, 0.01) == "energy gain"
    assert bs.classify_confinement({**base, "energy_ratio_max": 1.3, "total_energy": [1.0, 1.2, 1.25, 1.3]}, 0.01) == "growing"
    assert bs.classify_confinement({**base, "outcome": "runaway"}, 0.01) == "runaway"
    assert bs.classify_confinement({**base, "outcome": "detector"}, 0.01) == "detector"


def _main(argv) -> int:
    """The benchmark as ``turbsph bench stability ARGV`` runs it (parser and entry point)."""
    import argparse

    ap = argparse.ArgumentParser()
    bs.add_arguments(ap)
    return bs.run(ap.parse_args(argv))


def test_benchmark_entry_point_writes_json_and_markdown(tmp_path):
    """The bench end to end; the strong trial (epsilon 5, Eq. 6 everywhere as the paper writes it) must run away
    (on vortex cores only, the same trial did not run away)."""
    md = tmp_path / "stability.md"
    md.write_text(f"# Stability\n\nhand-written text\n\n{bs.RESULTS_BEGIN}\nold\n{bs.RESULTS_END}\n\nmore text\n")
    out = tmp_path / "stability.json"
    code = _main([
        "--frames", "5", "--set", "particles.spacing=0.03", "--set", 'boundary.pressure="akinci"', "--set", 'turbulence.confine="everywhere"', "--solvers", "pcisph", "--turbulence", "off", "--tol", "0.5", "--scan", "0.5",
        "--epsilons", "0,5", "--runaway", "0.5", "--json", str(out), "--markdown", str(md), "--machine", "test VM",
    ])
    assert code == 0
    result = json.loads(out.read_text())
    assert result["machine"]["description"] == "test VM" and result["particles"] == 936
    assert {"cpu", "logical_cpus", "warp", "device"} <= set(result["machine"]) and result["detector_failures"] == []
    (sweep,) = result["cfl_sweeps"]
    assert sweep["solver"] == "pcisph" and sweep["smallest_unstable_cfl"] == 1.0
    conf = result["confinement"]
    assert [t["epsilon"] for t in conf["trials"]] == [0.0, 5.0]
    assert conf["trials"][1]["class"] == "runaway", "a low runaway factor stops the strong-confinement trial"
    assert conf["safe_epsilon_max"] == 0.0 and conf["first_unbounded_epsilon"] == 5.0, conf["trials"][0]
    text = md.read_text()
    assert text.startswith("# Stability\n\nhand-written text") and text.rstrip().endswith("more text")
    assert "old" not in text and "### Largest stable CFL number" in text and "| PCISPH | off |" in text
    assert _main(["--render", str(out), "--markdown", str(md)]) == 0, "re-rendering a saved result runs nothing"
    assert md.read_text() == text


def test_an_unclear_detector_message_is_a_failed_case():
    """The exit status is 3 when the unstable run just above a limit did not end in the detector's clear message.

    Broken on purpose: ``detector_failures`` returning [] always made this fail.
    """
    clear = {"clear": True, "missing": []}
    sweep = {"solver": "pcisph", "turbulence": "off",
             "detector": {"cfl": 1.0, "outcome": "detector", "message": "m", "message_check": clear, "frames_before_were_finite": True}}
    assert bs.detector_failures([sweep], None) == []
    unclear = {**sweep, "detector": {**sweep["detector"], "message_check": {"clear": False, "missing": ["position"]}}}
    assert bs.detector_failures([unclear], None) == ["pcisph turbulence off at CFL 1: detector"]
    nonfinite = {**sweep, "detector": {**sweep["detector"], "outcome": "non-finite frame", "frames_before_were_finite": False}}
    assert len(bs.detector_failures([nonfinite], None)) == 1


def test_walls_that_stop_holding_the_fluid_end_the_run_with_a_clear_message():
    """WCSPH with a 0.5 m/s sound speed at CFL 1 drives the quick dam break's water into the floor in its first frame:
    the drift's wall net stops about 250 particle-steps at the floor's first layer in 7 steps, far more than 1 in 1,000
    of the 3,360 particles a step, and the run ends with the detector's one line saying so, where and when. Broken on
    purpose: the limit raised a millionfold (the trial ran all its frames and was called stable, the water piled on
    the floor)."""
    r = bs.run_trial(['solver.method="wcsph"', "solver.cfl=1.0", "solver.wcsph.speed_of_sound=0.5", "solver.max_dt=0.05"], frames=FRAMES)
    assert r["outcome"] == "detector", r
    assert "the walls no longer hold the fluid" in r["message"] and "particle-steps were stopped" in r["message"], r["message"]
    assert r["message_check"] == {"clear": True, "missing": []}, r
    assert r["frames_reached"] == 0, r


def test_a_stable_cfl_1_above_an_unstable_one_is_not_the_limit(monkeypatch):
    """The sweep's logic on a stubbed trial (no simulation): stable at CFL 1 but not at 0.9, stable from 0.85 down, and
    creating energy above 0.8 (as PCISPH on the quick dam break, docs/stability.md). The limit is the largest CFL with
    every CFL tried below it stable (0.85, from the scan down to two stable grid values and the bisection), 1 is
    reported as stable above an unstable CFL, the energy-consistent limit is 0.8, and 0.9 is the failure checked.
    Broken on purpose: CFL 1 trusted alone (the sweep stopped at it: no limit, one trial); the limit not recomputed
    over every trial after the energy scan (the bisection's unrounded 0.8500000000000001)."""

    def fake_trial(overrides, **kwargs):
        cfl = float([o for o in overrides if o.startswith("solver.cfl=")][0].split("=")[1])
        stable = cfl == 1.0 or cfl <= 0.85
        return {"cfl": cfl, "stable": stable, "outcome": "stable" if stable else "detector", "energy_ratio_max": 1.05 if cfl > 0.8 else 1.0,
                "message": None if stable else "simulation unstable: ...", "message_check": {"clear": True, "missing": []},
                "frames_reached": 15 if stable else 3, "steps": 100, "wall_seconds": 0.0}

    monkeypatch.setattr(bs, "run_trial", fake_trial)
    s = bs.cfl_sweep("pcisph", "off", frames=15, tol=1 / 32, scan=0.1)
    assert s["largest_stable_cfl"] == 0.85, s["largest_stable_cfl"]
    assert s["stable_above_an_unstable_cfl"] == [1.0]
    assert s["smallest_unstable_cfl"] == 0.875 and s["largest_energy_consistent_cfl"] == 0.8
    assert s["bound"].startswith("scan down"), s["bound"]
