"""Accuracy benchmark: run time against error for every validation case and a set of solver settings.

    turbsph bench accuracy [--cases hydrostatic,taylor_green_2d,surge_front,poiseuille,taylor_green_3d,spheric_test2]
        [--quick] [--levels 0.02,...] [--out DIR] [--device cpu] [--replot]

For each case (``pipelines/validation.py``) a plan of configurations is run: a particle-spacing ladder
for WCSPH and PCISPH, and at the case's base spacing plain leap-frog vs Hermite
(``turbulence.hermite = true``), turbulence off vs on (``turbulence.normal.k = 1``,
``turbulence.small.k = 0.05``, ``turbulence.large.k = 0.5``), both together (the paper's method) and the
CFL number. Each run records its cost (wall and process-CPU seconds of the stepping, steps, particles)
and its error against the case's reference. Written to DIR (default ``runs/bench_accuracy``):

- ``accuracy.json``: hardware, plan, every run's configuration, cost, error and metrics;
- ``accuracy.md``: one Markdown table per case;
- ``accuracy_pareto.png``: run time vs error per case (log-log) with the Pareto front;
- ``tgv3d_energy.png``, ``poiseuille_profile.png``, ``spheric_gauges.png``: the time series / profiles behind
  three of the cases (pipelines/bench/accuracy_plots.py).

``spheric_test2`` (SPHERIC benchmark 2, the dam break against a box, against the experiment of Kleefsman et
al. 2005; estimators and errors in pipelines/bench/spheric.py) runs the conventional solver and the paper's
method at d = 40 and 30 mm on the CPU, and also at 20 mm on a CUDA device (``--device cuda``).

``--quick`` runs the coarsest level and one variant of each case over a shorter time (the tests use it).
``--levels`` keeps only the configurations at the given levels (e.g. ``--levels 0.02``: a device's finest spacing).
A configuration that goes unstable is recorded with ``status = "unstable"`` and its message, and the
sweep goes on (an unstable configuration is a result). A configuration that fails otherwise (an error,
a missing scene or reference file, a non-finite error measure) is recorded with ``status = "failed"``.
Exit status: 0 every configuration ran (even unstable ones), 3 one or more failed, 2 bad arguments.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Sequence

from . import spheric
from .accuracy_plots import pareto_front, plot_pareto, plot_poiseuille, plot_spheric, plot_tgv3d
from .common import bad_input, exit_status, fmt, hardware, log as _stderr, parse_floats, resolve_device, source_version, write_json

__all__ = ["CASES", "SCHEMA", "Config", "Case", "run", "run_case", "add_arguments", "markdown", "write_outputs", "failed_runs", "pareto_front"]

SCHEMA = "turbsph-bench-accuracy/1"
TURBULENCE_ON = ("turbulence.normal.k=1.0", "turbulence.small.k=0.05", "turbulence.large.k=0.5")


# ----------------------------------------------------------------------------------------
# configurations
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Config:
    """One point of a sweep. ``level`` is the case's resolution parameter (a spacing in m, or n for n^3 particles)."""

    level: float
    method: str = "wcsph"
    hermite: bool = False
    turbulence: str = "off"  # off | on (all three scales) | normal | small | large
    cfl: float = 0.4
    support_factor: float = 2.0
    group: str = "spacing"  # what the run varies (plot colour): spacing | method | hermite | turbulence | method+turb | cfl | support

    def overrides(self) -> list[str]:
        out = [f"solver.method={self.method}", f"solver.cfl={self.cfl!r}", f"turbulence.hermite={'true' if self.hermite else 'false'}"]
        if self.support_factor != 2.0:
            out.append(f"particles.support_factor={self.support_factor!r}")
        if self.turbulence == "on":
            out += list(TURBULENCE_ON)
        elif self.turbulence in ("normal", "small", "large"):
            out += [o for o in TURBULENCE_ON if o.startswith(f"turbulence.{self.turbulence}.")]
        elif self.turbulence != "off":
            raise ValueError(f"unknown turbulence setting {self.turbulence!r}")
        return out

    def label(self, level_name: str) -> str:
        parts = [f"{level_name}", self.method.upper()]
        parts.append("Hermite" if self.hermite else "LF")
        parts.append("turb " + self.turbulence if self.turbulence != "off" else "turb off")
        parts.append(f"CFL {self.cfl:g}")
        if self.support_factor != 2.0:
            parts.append(f"H={self.support_factor:g}d")
        return ", ".join(parts)


def _variants(base: Config, *, cfls=(0.2, 0.8), other_method: Optional[str] = None, extra: Sequence[Config] = ()) -> list[Config]:
    r = dataclasses.replace
    out = []
    if other_method:
        out.append(r(base, method=other_method, group="method"))
    out += [
        r(base, hermite=True, group="hermite"),
        r(base, turbulence="on", group="turbulence"),
        r(base, hermite=True, turbulence="on", group="method+turb"),
    ]
    out += [r(base, cfl=c, group="cfl") for c in cfls]
    out += list(extra)
    return out


# ----------------------------------------------------------------------------------------
# cases
# ----------------------------------------------------------------------------------------


@dataclass
class Case:
    name: str
    title: str
    reference: str
    error_key: str  # the metric plotted and used for the Pareto front
    error_label: str
    columns: Sequence[tuple[str, str, str]]  # (metric key, column title, format) for the table
    level_name: Callable[[float], str]
    run: Callable[[Config, bool, str], dict]  # (config, quick, device) -> metrics
    plan: Callable[[bool], list[Config]]
    notes: str = ""
    derive: Optional[Callable[[dict], dict]] = None  # metrics re-derived from a stored run's series (--replot)
    device_plan: Optional[Callable[[bool, str], list[Config]]] = None  # a plan that depends on the device (used instead of plan)

    def configs(self, quick: bool, device: str) -> list[Config]:
        return self.device_plan(quick, device) if self.device_plan else self.plan(quick)


def _hydro_overrides(d: float) -> list[str]:
    z = 6 * d  # the slab keeps 6 layers (periodic z must exceed 2H)
    return [f"particles.spacing={d!r}", f"domain.hi=[0.4, 0.6, {z!r}]", f"fluid_blocks.0.hi=[0.4, 0.4, {z!r}]"]


def _run_hydrostatic(cfg: Config, quick: bool, device: str) -> dict:
    v = _validation()

    frames = 10 if quick else 15
    ov = _hydro_overrides(cfg.level) + [o for o in cfg.overrides() if not o.startswith("solver.method=")] + [f"output.frames={frames}"]
    r = v.run_hydrostatic(cfg.method, ov, average_frames=5, device=device, warmup=True)
    if not r["inside"]:
        raise _Unstable("a particle left the tank")
    return r


def _run_tgv2d(cfg: Config, quick: bool, device: str) -> dict:
    v = _validation()

    d = cfg.level
    layers = max(5, int(math.floor(2 * cfg.support_factor)) + 1)
    z = layers * d
    ov = [f"particles.spacing={d!r}", f"domain.hi=[1.0, 1.0, {z!r}]", f"fluid_blocks.0.hi=[1.0, 1.0, {z!r}]", "output.frame_rate=10"]
    return v.run_taylor_green(ov + cfg.overrides(), t_end=0.2 if quick else 0.5, device=device, warmup=True)


def _run_surge(cfg: Config, quick: bool, device: str) -> dict:
    v = _validation()

    d = cfg.level
    z = 5 * d
    ov = [f"particles.spacing={d!r}", f"domain.hi=[0.4, 0.3, {z!r}]", f"fluid_blocks.0.hi=[0.1, 0.2, {z!r}]"]
    return v.run_surge_front(ov + cfg.overrides(), t_max=1.5 if quick else 2.8, device=device, warmup=True)


def _run_poiseuille(cfg: Config, quick: bool, device: str) -> dict:
    v = _validation()

    layers = max(5, int(math.floor(2 * cfg.support_factor)) + 1)
    ov = v.poiseuille_overrides(cfg.level, length_layers=max(6, layers), depth_layers=layers)
    return v.run_poiseuille(ov + cfg.overrides(), t_end=1.0 if quick else 2.5, device=device, warmup=True)


def _run_tgv3d(cfg: Config, quick: bool, device: str) -> dict:
    v = _validation()

    ov = v.taylor_green_3d_overrides(int(cfg.level)) + cfg.overrides()
    r = v.run_taylor_green_3d(ov, t_end=0.5 if quick else 3.0, device=device, warmup=True)
    return r


def _run_spheric(cfg: Config, quick: bool, device: str) -> dict:
    """SPHERIC test 2: the conventional overrides first, then the configuration's (so "turb on" + Hermite is the scene's method)."""
    from turbsph.solver.scene import CONVENTIONAL_OVERRIDES

    ov = [*CONVENTIONAL_OVERRIDES, f"particles.spacing={cfg.level!r}", *cfg.overrides()]
    r = spheric.run_spheric(ov, t_end=spheric.QUICK_T_END if quick else spheric.FULL_T_END, device=device, warmup=True)
    if r["outside_tank_max"]:
        raise _Unstable(f"{r['outside_tank_max']} particles left the tank")
    return r


#: SPHERIC test 2's spacings: the CPU runs the first two, a CUDA device all three
SPHERIC_SPACINGS_CPU = (0.04, 0.03)
SPHERIC_SPACINGS_GPU = (0.04, 0.03, 0.02)


def _plan_spheric(quick: bool, device: str = "cpu") -> list[Config]:
    if quick:
        return [Config(SPHERIC_SPACINGS_CPU[0], "pcisph")]
    out = []
    for d in SPHERIC_SPACINGS_GPU if device.startswith("cuda") else SPHERIC_SPACINGS_CPU:
        out += [Config(d, "pcisph"), Config(d, "pcisph", hermite=True, turbulence="on", group="method+turb")]
    return out


def _plan_hydrostatic(quick: bool) -> list[Config]:
    if quick:
        return [Config(0.04, "wcsph"), Config(0.04, "pcisph", group="method")]
    # WCSPH at d = 2 cm takes ~5,300 steps (c = 28 m/s), PCISPH ~750: the method variants run on PCISPH,
    # the CFL variant on WCSPH (PCISPH's step is max_dt = 2 ms here, not the CFL)
    r = dataclasses.replace
    base = Config(0.02, "pcisph", group="method")
    return [
        Config(0.04, "wcsph"),
        Config(0.02, "wcsph"),
        Config(0.04, "pcisph", group="method"),
        base,
        Config(2 / 150, "pcisph", group="method"),
        r(base, hermite=True, group="hermite"),
        r(base, turbulence="on", group="turbulence"),
        r(base, hermite=True, turbulence="on", group="method+turb"),
        Config(0.02, "wcsph", cfl=0.8, group="cfl"),
    ]


def _plan_tgv2d(quick: bool) -> list[Config]:
    if quick:
        return [Config(0.05, "wcsph"), Config(0.05, "wcsph", hermite=True, group="hermite")]
    base = Config(1 / 30, "wcsph")
    ladder = [Config(0.05, "wcsph"), base, Config(0.025, "wcsph"), Config(1 / 30, "pcisph", group="method")]
    return ladder + _variants(base)


def _plan_surge(quick: bool) -> list[Config]:
    if quick:
        return [Config(0.01, "pcisph")]
    base = Config(1 / 150, "pcisph")
    ladder = [Config(0.01, "pcisph"), base, Config(0.005, "pcisph"), Config(0.01, "wcsph", group="method"), Config(1 / 150, "wcsph", group="method")]
    # PCISPH's step here is the scene's max_dt (0.5 ms), not the CFL: the CFL sweep is on WCSPH
    r = dataclasses.replace
    wbase = Config(0.01, "wcsph", group="cfl")
    return ladder + [
        r(base, hermite=True, group="hermite"),
        r(base, turbulence="on", group="turbulence"),
        r(base, hermite=True, turbulence="on", group="method+turb"),
        r(wbase, cfl=0.2),
        r(wbase, cfl=0.8),
    ]


def _plan_poiseuille(quick: bool) -> list[Config]:
    if quick:
        return [Config(0.1, "wcsph")]
    base = Config(0.05, "wcsph")
    ladder = [Config(0.1, "wcsph"), base, Config(1 / 30, "wcsph"), Config(0.1, "pcisph", group="method"), Config(0.05, "pcisph", group="method")]
    extra = [Config(0.05, "wcsph", support_factor=3.0, group="support"), Config(0.1, "wcsph", support_factor=3.0, group="support")]
    return ladder + _variants(base, extra=extra)


def _plan_tgv3d(quick: bool) -> list[Config]:
    if quick:
        return [Config(16, "wcsph")]
    r = dataclasses.replace
    base = Config(24, "wcsph")
    return [
        Config(16, "wcsph"),
        base,
        Config(32, "wcsph"),
        r(base, method="pcisph", group="method"),
        r(base, hermite=True, group="hermite"),
        r(base, turbulence="normal", group="turbulence"),
        r(base, turbulence="small", group="turbulence"),
        r(base, turbulence="large", group="turbulence"),
        r(base, turbulence="on", group="turbulence"),
        r(base, hermite=True, turbulence="on", group="method+turb"),
        r(base, cfl=0.8, group="cfl"),
    ]


def _spacing_name(d: float) -> str:
    return f"d={d * 1000:.3g} mm"


CASES: dict[str, Case] = {
    "hydrostatic": Case(
        name="hydrostatic",
        title="Hydrostatic tank (0.4 m water column, slab 6 spacings deep, 1.5 s settling)",
        reference="p = rho0 |g| (H - y)",
        error_key="bin_error_max",
        error_label="max layer pressure error / rho0 g H",
        columns=(("bin_error_max", "max layer error", "pct"), ("bin_error_mean", "mean layer error", "pct"), ("slope_error", "dp/dy error", "pct"), ("max_speed", "max speed [m/s]", ".3f")),
        level_name=_spacing_name,
        run=_run_hydrostatic,
        plan=_plan_hydrostatic,
    ),
    "taylor_green_2d": Case(
        name="taylor_green_2d",
        title="Taylor-Green vortex 2D, Re 100, t = 0.5 (periodic unit square, slab 5 spacings deep)",
        reference="u = U e^{bt} (-cos 2 pi x sin 2 pi y, sin 2 pi x cos 2 pi y), b = -8 pi^2 / Re",
        error_key="l1_end",
        error_label="L1 velocity error at t = 0.5",
        columns=(("l1_end", "L1 velocity error", "pct"), ("ke_error_end", "energy error", "pct"), ("decay_rate_error", "decay-rate error", "pct")),
        level_name=lambda d: f"d=L/{1 / d:.0f}",
        run=_run_tgv2d,
        plan=_plan_tgv2d,
    ),
    "surge_front": Case(
        name="surge_front",
        title="2D dam break surge front, Koshizuka & Oka geometry (a = 0.1 m), T <= 2.8",
        reference="Koshizuka & Oka 1996; Martin & Moyce 1952 (n^2 = 2)",
        error_key="ko1996",
        error_label="mean |Z - Z_exp| / Z_exp (Koshizuka & Oka)",
        columns=(("ko1996", "vs K&O 1996", "pct"), ("mm_a1.125in", "vs M&M a=1.125 in", "pct"), ("mm_a2.25in", "vs M&M a=2.25 in", "pct")),
        level_name=_spacing_name,
        run=_run_surge,
        plan=_plan_surge,
    ),
    "poiseuille": Case(
        name="poiseuille",
        title="Plane Poiseuille start-up, Re 20, walls 2D = 1 m apart, t = 0.5 D^2/nu",
        reference="series solution of the start-up (steady: u = f/(2 nu) (D^2 - y^2))",
        error_key="l2_end",
        error_label="L2 relative error of u_x(y) at t = 0.5 D^2/nu",
        columns=(("l2_end", "L2 profile error", "pct"), ("umax_error_end", "centre speed error", "spct"), ("cross_flow", "cross-flow rms / U", "pct")),
        level_name=lambda d: f"2D/d={1 / d:.0f}",
        run=_run_poiseuille,
        plan=_plan_poiseuille,
    ),
    "taylor_green_3d": Case(
        name="taylor_green_3d",
        title="Taylor-Green vortex 3D, Re 1600, t <= 3 (periodic box [-pi, pi]^3, U0 = L = rho0 = 1, c = 10)",
        reference="spectral DNS 512^3 (HiOCFD C3.5): E(t), -dE/dt",
        error_key="energy_error_mean",
        error_label="mean over t <= 3 of |E / E_DNS - 1|",
        columns=(
            ("energy_error_mean", "mean abs E error", "pct"),
            ("energy_error_end", "E(3)/E_DNS - 1", "spct"),
            ("dissipation_ratio", "-dE/dt over [1, 3] / DNS", ".2f"),
            ("dissipation_late_ratio", "-dE/dt over [2, 3] / DNS", ".2f"),
        ),
        level_name=lambda n: f"{int(n)}^3",
        run=_run_tgv3d,
        plan=_plan_tgv3d,
        notes="DNS: E(3) = 0.1231 (1.6 % below E(0) = 0.125); mean -dE/dt over [1, 3] = 8.0e-4, over [2, 3] = 9.3e-4. "
        "A negative dissipation ratio means the energy grows (confinement adds more than SPH dissipates).",
        derive=lambda series: _validation().tgv3d_metrics(series["times"], series["energy"]),
    ),
    "spheric_test2": Case(
        name="spheric_test2",
        title=spheric.CASE_TITLE,
        reference="Kleefsman et al. 2005 (MARIN experiment): water heights H1-H4, pressure P1 on the box",
        error_key="gauge_error_mean",
        error_label="mean over 4 gauges of mean |h - h_exp| / 0.55 m, t <= 2.5 s",
        columns=spheric.CASE_COLUMNS,
        level_name=_spacing_name,
        run=_run_spheric,
        plan=_plan_spheric,
        device_plan=_plan_spheric,
        notes=spheric.CASE_NOTES,
        derive=lambda series: spheric.compare(series),
    ),
}


class _Unstable(RuntimeError):
    pass


# ----------------------------------------------------------------------------------------
# running
# ----------------------------------------------------------------------------------------


def _validation():
    """turbsph.pipelines.validation (imported when a case runs: it imports the solver)."""
    from turbsph.pipelines import validation

    return validation


_SERIES_KEYS = {"times", "ke_ratio", "T", "Z", "l2", "energy", "energy_dns", "dissipation", "dissipation_dns", "profile_y", "profile_u", "profile_u_exact",
                *spheric.SERIES_KEYS}


def run_case(case: Case, *, quick: bool, device: str, log=print, on_run: Optional[Callable[[dict], None]] = None,
             levels: Optional[Sequence[float]] = None) -> dict:
    """Every configuration of ``case`` (only those at ``levels`` when given); ``on_run(partial)`` after each one (the case's
    result so far), so a long case keeps what it has."""
    from turbsph.solver.simulation import SimulationError

    runs = []
    configs = case.configs(quick, device)
    if levels:
        configs = [c for c in configs if any(math.isclose(c.level, lv, rel_tol=1e-9) for lv in levels)]
    for cfg in configs:
        label = cfg.label(case.level_name(cfg.level))
        load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        t0 = time.perf_counter()
        entry = {"label": label, "config": dataclasses.asdict(cfg), "overrides": cfg.overrides()}
        try:
            metrics = case.run(cfg, quick, device)
            err = metrics.get(case.error_key)
            ok = err is not None and math.isfinite(err)
            entry.update(status="ok" if ok else "failed", error=err if ok else None, message="" if ok else "error measure not finite")
        except (SimulationError, _Unstable) as exc:
            metrics = {}
            entry.update(status="unstable", error=None, message=" ".join(str(exc).split()))
        except Exception as exc:  # a bad configuration must not end a 20-minute sweep; recorded, shown in the table
            metrics = {}
            entry.update(status="failed", error=None, message=f"{type(exc).__name__}: " + " ".join(str(exc).split()))
        cost_keys = ("wall_seconds", "cpu_seconds", "steps", "frames", "particles", "pressure_iterations_per_step", "setup_seconds")
        for k in cost_keys:
            entry[k] = metrics.pop(k, None)
        entry["series"] = {k: metrics.pop(k) for k in list(metrics) if k in _SERIES_KEYS}
        entry["metrics"] = {k: v for k, v in metrics.items() if not isinstance(v, (list, dict))}
        entry["elapsed_seconds"] = time.perf_counter() - t0
        entry["load_average_1min_before"] = load0
        runs.append(entry)
        if entry["status"] == "ok":
            log(f"  {case.name}: {label}: {case.error_key} = {entry['error']:.4g}, {entry['wall_seconds']:.1f} s wall, {entry['cpu_seconds']:.1f} s CPU, {entry['steps']} steps, {entry['particles']} particles")
        else:
            log(f"  {case.name}: {label}: {entry['status']}: {entry['message'][:160]}")
        if on_run is not None:
            on_run(_case_result(case, runs))
    return _case_result(case, runs)


def _case_result(case: Case, runs: list) -> dict:
    return {
        "title": case.title,
        "reference": case.reference,
        "error_key": case.error_key,
        "error_label": case.error_label,
        "notes": case.notes,
        "runs": runs,
    }


def rederive(result: dict) -> None:
    """Recompute a case's derived metrics and plotted error from the series stored with each run (same functions as a live run)."""
    for name, case in result["cases"].items():
        spec = CASES.get(name)
        if spec is None:
            continue
        case["error_key"], case["error_label"], case["notes"], case["title"] = spec.error_key, spec.error_label, spec.notes, spec.title
        if spec.derive is None:
            continue
        for r in case["runs"]:
            if r["status"] != "ok":
                continue
            derived = spec.derive(r["series"])
            r["series"].update({k: v for k, v in derived.items() if k in _SERIES_KEYS})
            r["metrics"].update({k: v for k, v in derived.items() if k not in _SERIES_KEYS})
            r["metrics"].pop("energy_error_abs", None)
            r["error"] = r["metrics"][spec.error_key]



# ----------------------------------------------------------------------------------------
# output
# ----------------------------------------------------------------------------------------


def markdown(result: dict) -> str:
    hw = result["hardware"]
    lines = [
        "# Accuracy benchmark",
        "",
        f"Created {result['created']} by `turbsph bench accuracy{' --quick' if result['quick'] else ''}`; "
        f"device `{result['device']}`: {hw['cpu']}, {hw['logical_cpus']} logical CPUs, Warp {hw['warp']} ({hw['threads']}).",
        "Time = wall and process-CPU seconds of the stepping only (set-up, warm-up/compilation and the comparison excluded);",
        "Pareto = on the run-time (CPU) vs error front of its case. Status other than ok: the run went unstable (message in the JSON).",
        "",
    ]
    for name, case in result["cases"].items():
        spec = CASES.get(name)
        cols = spec.columns if spec else ((case["error_key"], case["error_key"], ".4g"),)
        ok = [r for r in case["runs"] if r["status"] == "ok"]
        front = {id(ok[i]) for i in pareto_front([(r["cpu_seconds"], r["error"]) for r in ok])}
        lines += [f"## {case['title']}", "", f"Reference: {case['reference']}. Error plotted: {case['error_label']}.", ""]
        if case.get("notes"):
            lines += [case["notes"], ""]
        head = ["configuration", "particles", "steps", "wall s", "CPU s"] + [c[1] for c in cols] + ["Pareto"]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(head) - 2) + [":---:"]) + "|")
        for r in case["runs"]:
            if r["status"] != "ok":
                lines.append(f"| {r['label']} | {r.get('particles') or '-'} | - | - | - | " + " | ".join(["-"] * len(cols)) + f" | {r['status']}: {r['message'][:90]} |")
                continue
            vals = [fmt(r["error"] if k == case["error_key"] else r["metrics"].get(k), f) for k, _, f in cols]
            lines.append(
                f"| {r['label']} | {r['particles']:,} | {r['steps']:,} | {r['wall_seconds']:.1f} | {r['cpu_seconds']:.1f} | "
                + " | ".join(vals)
                + f" | {'x' if id(r) in front else ''} |"
            )
        lines.append("")
    return "\n".join(lines) + "\n"



def write_outputs(result: dict, out: Path) -> list[Path]:
    """accuracy.json, accuracy.md and the plots in ``out``; the paths written."""
    paths = [write_json(out / "accuracy.json", result), out / "accuracy.md", out / "accuracy_pareto.png"]
    paths[1].write_text(markdown(result))
    plot_pareto(result, paths[2])
    if plot_tgv3d(result, out / "tgv3d_energy.png"):
        paths.append(out / "tgv3d_energy.png")
    if plot_poiseuille(result, out / "poiseuille_profile.png"):
        paths.append(out / "poiseuille_profile.png")
    if plot_spheric(result, out / "spheric_gauges.png"):
        paths.append(out / "spheric_gauges.png")
    return paths


def failed_runs(result: dict) -> list[str]:
    """'case: configuration: message' of every run that failed (not the unstable ones: they are results)."""
    return [f"{name}: {r['label']}: {r['message']}" for name, case in result["cases"].items() for r in case["runs"] if r["status"] == "failed"]


# ----------------------------------------------------------------------------------------
# command line
# ----------------------------------------------------------------------------------------


def add_arguments(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated cases (default all: {','.join(CASES)})")
    ap.add_argument("--quick", action="store_true", help="coarsest level, one or two configurations, shorter simulated time")
    ap.add_argument("--levels", default="", help="run only the configurations at these levels (spacings in m, or n for n^3), e.g. 0.02")
    ap.add_argument("--out", default="runs/bench_accuracy", help="output folder (default runs/bench_accuracy)")
    ap.add_argument("--device", default="cpu", help="Warp device (default cpu: the committed results are CPU runs)")
    ap.add_argument("--replot", action="store_true", help="rewrite the table and plots from DIR/accuracy.json without running")
    return ap


def run(args: argparse.Namespace, log=None) -> int:
    """``turbsph bench accuracy``; exit 3 when a configuration failed (unstable ones are results)."""
    log = log or _stderr
    out = Path(args.out)
    if args.replot:
        src = out / "accuracy.json"
        if not src.is_file():
            raise bad_input(f"bench accuracy --replot: {src} not found (run without --replot first)")
        result = json.loads(src.read_text())
        rederive(result)
        stamp = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        result["rederived"] = f"{stamp}: derived metrics and plotted errors recomputed from the stored series (--replot); runs and timings unchanged"
        for p in write_outputs(result, out):
            log(f"wrote {p}")
        print(markdown(result))
        return exit_status(len(failed_runs(result)))
    names = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = [c for c in names if c not in CASES]
    if unknown or not names:
        raise bad_input(f"bench accuracy: unknown case {unknown[0] if unknown else '(none)'}; known: {', '.join(CASES)}")
    levels = parse_floats("--levels", args.levels)
    device = resolve_device(args.device)
    if levels and not any(math.isclose(c.level, lv, rel_tol=1e-9) for n in names for c in CASES[n].configs(args.quick, device) for lv in levels):
        raise bad_input(f"bench accuracy --levels {args.levels}: no configuration of {', '.join(names)} is at these levels{' with --quick' if args.quick else ''}")
    result = {
        "schema": SCHEMA,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "quick": bool(args.quick),
        "device": device,
        "hardware": hardware(device),
        "source": source_version(),
        "command": "turbsph bench accuracy" + (" --quick" if args.quick else "") + (f" --cases {args.cases}" if args.cases != ",".join(CASES) else "")
        + (f" --levels {args.levels}" if levels else "") + (f" --device {args.device}" if args.device != "cpu" else ""),
        "cases": {},
    }
    t0 = time.perf_counter()
    for name in names:
        log(f"case {name} ...")
        def keep(partial: dict, name: str = name) -> None:  # after every configuration: a long sweep keeps what it has
            result["cases"][name] = partial
            write_outputs(result, out)

        result["cases"][name] = run_case(CASES[name], quick=args.quick, device=device, log=log, on_run=keep, levels=levels)
        result["total_seconds"] = time.perf_counter() - t0
        write_outputs(result, out)  # after every case: a long sweep keeps what it has
    for p in write_outputs(result, out):
        log(f"wrote {p}")
    print(markdown(result))
    failed = failed_runs(result)
    for f in failed:
        log(f"failed: {f}")
    log(f"total {time.perf_counter() - t0:.0f} s" + (f"; {len(failed)} configuration(s) failed" if failed else ""))
    return exit_status(len(failed))
