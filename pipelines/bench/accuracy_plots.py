"""The accuracy benchmark's plots (``turbsph bench accuracy``; pipelines/bench/accuracy.py writes them).

- :func:`plot_pareto`: run time vs error per case (log-log) with the Pareto front (:func:`pareto_front`);
- :func:`plot_tgv3d`, :func:`plot_poiseuille`, :func:`plot_spheric`: the time series / profiles behind three cases.

Each ``plot_*`` of a case returns False (and writes nothing) when the result has no successful run of it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence


def _validation():
    """turbsph.pipelines.validation (imported when a plot needs a reference: it imports the solver)."""
    from turbsph.pipelines import validation

    return validation

def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both time and error (ascending time)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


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
            if r["config"]["method"] != ("pcisph" if name in ("surge_front", "spheric_test2") else "wcsph") and group == "spacing":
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


def plot_spheric(result: dict, path: Path) -> bool:
    """SPHERIC test 2: the four gauges' water levels and P1 against the experiment (one line per run)."""
    case = result["cases"].get("spheric_test2")
    if not case or not any(r["status"] == "ok" for r in case["runs"]):
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from . import spheric

    ref = spheric.load_reference()
    ok = [r for r in case["runs"] if r["status"] == "ok"]
    t_max = max(r["series"]["times"][-1] for r in ok)
    sel = ref["times"] <= t_max + 1e-9
    fig, axes = plt.subplots(5, 1, figsize=(8.0, 12.5), sharex=True)
    panels = [(f"level_{g}", g, f"{g}: x = {x:g} m ({spheric.GAUGE_NOTES[g]}) [m]") for g, x in spheric.GAUGES.items()]
    panels.append(("p1", "p1", "P1: box face, 0.021 m up [Pa]"))
    for ax, (key, ref_key, ylabel) in zip(axes, panels):
        ax.set_prop_cycle(color=_colours(plt))
        ax.plot(ref["times"][sel], ref[ref_key][sel], "k-", lw=0.8 if key == "p1" else 1.6, label="experiment (Kleefsman et al. 2005)")
        for r in ok:
            ax.plot(np.asarray(r["series"]["times"]), r["series"][key], lw=1.0, label=_short_label(r))
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6.5, ncol=2)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("SPHERIC test 2 (dam break against a box): simulation against the experiment", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True
