"""Accuracy benchmark: run time against error for every validation case and a set of solver settings.

    turbsph bench accuracy [--cases hydrostatic,taylor_green_2d,surge_front,poiseuille,taylor_green_3d]
        [--quick] [--out DIR] [--device cpu] [--replot]

For each case (``pipelines/validation.py``) a plan of configurations is run: a particle-spacing ladder
for WCSPH and PCISPH, and at the case's base spacing plain leap-frog vs Hermite
(``turbulence.hermite = true``), turbulence off vs on (``turbulence.normal.k = 1``,
``turbulence.small.k = 0.05``, ``turbulence.large.k = 0.5``), both together (the paper's method) and the
CFL number. Each run records its cost (wall and process-CPU seconds of the stepping, steps, particles)
and its error against the case's reference. Written to DIR (default ``runs/bench_accuracy``):

- ``accuracy.json``: hardware, plan, every run's configuration, cost, error and metrics;
- ``accuracy.md``: one Markdown table per case;
- ``accuracy_pareto.png``: run time vs error per case (log-log) with the Pareto front;
- ``tgv3d_energy.png``, ``poiseuille_profile.png``: the time series / profiles behind two of the cases.

``--quick`` runs the coarsest level and one variant of each case over a shorter time (the tests use it).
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

from .common import bad_input, exit_status, fmt, hardware, log as _stderr, resolve_device, source_version, write_json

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


_SERIES_KEYS = {"times", "ke_ratio", "T", "Z", "l2", "energy", "energy_dns", "dissipation", "dissipation_dns", "profile_y", "profile_u", "profile_u_exact"}


def run_case(case: Case, *, quick: bool, device: str, log=print) -> dict:
    from turbsph.solver.simulation import SimulationError

    runs = []
    for cfg in case.plan(quick):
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


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both time and error (ascending time)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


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


_GROUP_STYLE = {
    "spacing": ("tab:blue", "o"),
    "method": ("tab:orange", "s"),
    "hermite": ("tab:green", "^"),
    "turbulence": ("tab:red", "v"),
    "method+turb": ("tab:purple", "D"),
    "cfl": ("tab:brown", "P"),
    "support": ("tab:gray", "X"),
}


def plot_pareto(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    cases = [(n, c) for n, c in result["cases"].items() if any(r["status"] == "ok" for r in c["runs"])]
    n = max(len(cases), 1)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.6 * ncol, 4.4 * nrow), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax, (name, case) in zip(axes.flat, cases):
        ok = [r for r in case["runs"] if r["status"] == "ok"]
        pts = [(max(r["cpu_seconds"], 1e-3), max(r["error"], 1e-6)) for r in ok]
        seen = set()
        for r, (t, e) in zip(ok, pts):
            group = r["config"]["group"]
            if r["config"]["method"] != ("pcisph" if name == "surge_front" else "wcsph") and group == "spacing":
                group = "method"
            colour, marker = _GROUP_STYLE.get(group, ("black", "o"))
            ax.scatter([t], [e], c=colour, marker=marker, s=46, label=None if group in seen else group, zorder=3, edgecolors="black", linewidths=0.4)
            seen.add(group)
            ax.annotate(_short_label(r), (t, e), fontsize=6.5, xytext=(3, 3), textcoords="offset points")
        front = pareto_front(pts)
        if front:
            fx = [pts[i][0] for i in front]
            fy = [pts[i][1] for i in front]
            sx, sy = [fx[0]], [fy[0]]
            for x, y in zip(fx[1:], fy[1:]):
                sx += [x, x]
                sy += [sy[-1], y]
            ax.plot(sx, sy, "-", color="black", lw=1.0, alpha=0.7, label="Pareto front", zorder=2)
        unstable = [r for r in case["runs"] if r["status"] != "ok"]
        if unstable:
            ax.text(0.02, 0.02, "unstable: " + "; ".join(_short_label(r) for r in unstable), transform=ax.transAxes, fontsize=6.5, color="tab:red", va="bottom")
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):  # labels at 1, 2, 5 x 10^k only: no overlapping minor labels
            axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("run time [CPU s]")
        ax.set_ylabel(case["error_label"], fontsize=8)
        ax.set_title(name.replace("_", " "), fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6.5, loc="best")
    fig.suptitle(f"turbsph accuracy vs run time ({result['hardware']['cpu']}, Warp CPU, {result['created'][:10]})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _short_label(r: dict) -> str:
    c = r["config"]
    lab = r["label"].split(",")[0]
    bits = [lab]
    if c["group"] in ("method",) or c["method"] == "pcisph":
        bits.append(c["method"][:2].upper())
    if c["hermite"]:
        bits.append("H")
    if c["turbulence"] != "off":
        bits.append("T" if c["turbulence"] == "on" else "T" + c["turbulence"][0].upper())
    if c["cfl"] != 0.4:
        bits.append(f"cfl{c['cfl']:g}")
    if c.get("support_factor", 2.0) != 2.0:
        bits.append(f"H={c['support_factor']:g}d")
    return " ".join(bits)


def _colours(plt) -> list:
    """20 distinguishable line colours: tab20's dark shades, then its light ones."""
    return [plt.cm.tab20(i) for i in range(0, 20, 2)] + [plt.cm.tab20(i) for i in range(1, 20, 2)]


def plot_tgv3d(result: dict, path: Path) -> bool:
    case = result["cases"].get("taylor_green_3d")
    if not case or not any(r["status"] == "ok" for r in case["runs"]):
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    load_tgv3d_reference = _validation().load_tgv3d_reference

    ref = load_tgv3d_reference()
    t_max = max(max(r["series"]["times"]) for r in case["runs"] if r["status"] == "ok")
    sel = ref[:, 0] <= t_max + 1e-9
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6))
    for a in (a1, a2):
        a.set_prop_cycle(color=_colours(plt))
    a1.plot(ref[sel, 0], ref[sel, 1], "k-", lw=2.5, label="DNS 512^3")
    a2.plot(ref[sel, 0], ref[sel, 2], "k-", lw=2.5, label="DNS 512^3")
    for r in case["runs"]:
        if r["status"] != "ok":
            continue
        t = np.array(r["series"]["times"])
        a1.plot(t, r["series"]["energy"], lw=1.2, label=_short_label(r))
        a2.plot(t, r["series"]["dissipation"], lw=1.0, label=_short_label(r))
    a1.set_xlabel("t [L/U0]")
    a1.set_ylabel("kinetic energy E")
    a2.set_xlabel("t [L/U0]")
    a2.set_ylabel("dissipation rate -dE/dt")
    a2.set_yscale("symlog", linthresh=1e-3)
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=6.5, ncol=2)
    fig.suptitle("3D Taylor-Green vortex, Re 1600: SPH against the spectral DNS", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def plot_poiseuille(result: dict, path: Path) -> bool:
    case = result["cases"].get("poiseuille")
    if not case or not any(r["status"] == "ok" for r in case["runs"]):
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    ax.set_prop_cycle(color=_colours(plt))
    first = True
    for r in case["runs"]:
        if r["status"] != "ok":
            continue
        s = r["series"]
        if first:
            import numpy as np

            poiseuille_profile = _validation().poiseuille_profile

            m = r["metrics"]
            D, c0 = m["half_width"], m["centre"]
            y = np.linspace(c0 - D, c0 + D, 201)
            kw = dict(force=m["force"], nu=m["viscosity"], half_width=D)
            ax.plot(poiseuille_profile(y - c0, s["times"][-1], **kw), y, "k-", lw=2.5, label=f"series solution, t = {s['times'][-1]:g} s")
            ax.plot(poiseuille_profile(y - c0, math.inf, **kw), y, "k--", lw=1, label="steady")
            first = False
        ax.plot(s["profile_u"], s["profile_y"], ".-", lw=0.8, ms=3, label=_short_label(r))
    ax.set_xlabel("u_x [m/s] (layer mean)")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6.5)
    ax.set_title("Poiseuille start-up at t = 0.5 D^2/nu", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def write_outputs(result: dict, out: Path) -> list[Path]:
    """accuracy.json, accuracy.md and the plots in ``out``; the paths written."""
    paths = [write_json(out / "accuracy.json", result), out / "accuracy.md", out / "accuracy_pareto.png"]
    paths[1].write_text(markdown(result))
    plot_pareto(result, paths[2])
    if plot_tgv3d(result, out / "tgv3d_energy.png"):
        paths.append(out / "tgv3d_energy.png")
    if plot_poiseuille(result, out / "poiseuille_profile.png"):
        paths.append(out / "poiseuille_profile.png")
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
    device = resolve_device(args.device)
    result = {
        "schema": SCHEMA,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "quick": bool(args.quick),
        "device": device,
        "hardware": hardware(device),
        "source": source_version(),
        "command": "turbsph bench accuracy" + (" --quick" if args.quick else "") + (f" --cases {args.cases}" if args.cases != ",".join(CASES) else ""),
        "cases": {},
    }
    t0 = time.perf_counter()
    for name in names:
        log(f"case {name} ...")
        result["cases"][name] = run_case(CASES[name], quick=args.quick, device=device, log=log)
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
