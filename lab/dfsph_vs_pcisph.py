"""DFSPH against PCISPH on the shipped dam break: wall time to 1 s simulated at the same mean compression (CPU).

    python lab/dfsph_vs_pcisph.py docs/benchmarks/cpu/dfsph_vs_pcisph.json [--sim-time 1.0] [--cases NAME,...]
        [--device cpu|cuda] [--particles N] [--warmup]

The dam break of sample_scenes/dam_break.toml (24,000 particles, or about N at a finer spacing), conventional (Hermite
and every scale off), on the CPU with every core (range launches) or on CUDA (step graphs). --warmup runs one frame of
each case first, untimed, so that kernel compilation and graph capture stay out of the wall time. Each case is a set of scene overrides; PCISPH at its defaults is the
reference. For every frame the density field the solver summed (or carried) at its last step gives the mean compression
mean_i max(rho_i / rho0 - 1, 0) over the fluid and the peak rho / rho0, and the density summed at the frame's positions
the same two (summed_*: the volume the particles fill, the measure that compares a carried density with a summed one),
and over the particles with a complete support (at least the start lattice's median neighbour count) the summed
density's mean and 5th percentile and the carried minus the summed density (interior_per_frame); the table reports their means and maxima over
the frames, wall and CPU seconds, steps, mean step and iterations per step. The issue's comparison is the wall time of
a DFSPH case whose mean compression is at or below PCISPH's.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
CONVENTIONAL = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0"]


def dfsph(tolerance: float, cfl: float = 0.4, warm_start: float = 0.5) -> list[str]:
    """DFSPH with both tolerances at ``tolerance`` (a fraction of rho0), the scene's CFL unless another is given, and the
    warm start the records were made with (0.5, SPlisHSPlasH's; the default is 0)."""
    return ["solver.method=dfsph", "solver.dfsph.chebyshev=0", f"solver.dfsph.max_density_error={tolerance:g}", f"solver.dfsph.max_divergence_error={tolerance:g}",
            *([f"solver.cfl={cfl:g}"] if cfl != 0.4 else []), f"solver.dfsph.warm_start={warm_start:g}"]


CASES = {
    "pcisph": ["solver.method=pcisph"],
    **{f"dfsph_tol{tol}_cfl{cfl}": dfsph(float(tol), cfl)
       for tol, cfl in [("1e-2", 0.4), ("1e-2", 0.6), ("1e-2", 0.8), ("5e-3", 0.8), ("2e-3", 0.8), ("3e-3", 0.8), ("1e-2", 0.5)]},
    "dfsph_default_cfl0.4": ["solver.method=dfsph", "solver.dfsph.warm_start=0.5", "solver.dfsph.chebyshev=0", "solver.dfsph.max_density_error=1e-3"],  # the default when the records were made
    **{f"dfsph_tol{tol}_cfl0.8_cold": dfsph(float(tol), 0.8, warm_start=0.0) for tol in ("2e-3", "2.5e-3", "3e-3")},  # the default warm start, 0
    "dfsph_default": ["solver.method=dfsph"],
    "dfsph_tol2.5e-3_cfl0.8_cold_no_divergence": [*dfsph(2.5e-3, 0.8, warm_start=0.0), "solver.dfsph.divergence_solve=false"],
    # the density named (the default "auto" takes the surface-carried one in this scene, which has no emitters or obstacles)
    "pcisph_surface": ["solver.method=pcisph", "solver.pcisph.density=surface_carried"],
    "dfsph_surface_tol3e-3_cfl0.8_cold": [*dfsph(3e-3, 0.8, warm_start=0.0), "solver.dfsph.density=surface_carried"],
    "pcisph_summation": ["solver.method=pcisph", "solver.pcisph.density=summation"],
    "dfsph_summation_tol3e-3_cfl0.8_cold": [*dfsph(3e-3, 0.8, warm_start=0.0), "solver.dfsph.density=summation"],
    # the Chebyshev semi-iteration over the Jacobi steps (solver.dfsph.chebyshev = rho)
    **{f"dfsph_tol{tol}_cfl0.8_cold_chebyshev{rho}": [*dfsph(float(tol), 0.8, warm_start=0.0), f"solver.dfsph.chebyshev={rho}"]
       for tol in ("2e-3", "2.5e-3", "3e-3") for rho in ("0.8", "0.9", "0.95")},
}


def summed_density(sim) -> tuple[np.ndarray, np.ndarray]:
    """rho = sum m W at the current positions (neighbour lists rebuilt; the next step rebuilds them anyway): the volume the
    particles actually fill, whichever density the solver carries; and each particle's fluid + wall neighbour count."""
    import warp as wp

    from turbsph.solver.density import compute_density

    s, b, n = sim.state, sim.boundary, sim.state.count
    sim._neighbors()
    out = wp.zeros(s.capacity, dtype=float, device=s.device)
    sim.launch(compute_density, n, [s.x, sim.fluid_nb.lists, b.x, b.psi, b.lists, sim.params, out])
    counts = sim.fluid_nb.lists.count.numpy()[:n] + b.lists.count.numpy()[:n]
    return out.numpy()[:n], counts


def run_case(name: str, sim_time: float, device: str = "cpu", spacing_override: list[str] | None = None, warmup: bool = False) -> dict:
    scene = load_scene(REPO / "sample_scenes" / "dam_break.toml", [*CONVENTIONAL, *CASES[name], *(spacing_override or [])])
    frames = max(1, round(sim_time * scene.output.frame_rate))
    if warmup:
        Simulation(scene, device=device).advance_frame()
    sim = Simulation(scene, device=device)
    rho0 = sim.model.rest_density
    mean_compression, peak, summed_compression, summed_peak, interior = [], [], [], [], []
    full_count = None
    wall0, cpu0 = time.perf_counter(), time.process_time()
    status = "ok"
    try:
        for _ in range(frames):
            sim.advance_frame()
            rho = sim.frame().point_data["density"] / rho0
            mean_compression.append(float(np.maximum(rho - 1.0, 0.0).mean()))
            peak.append(float(rho.max()))
            summed, counts = summed_density(sim)
            summed = summed / rho0
            summed_compression.append(float(np.maximum(summed - 1.0, 0.0).mean()))
            summed_peak.append(float(summed.max()))
            if full_count is None:
                full_count = int(np.median(counts))  # the start lattice's interior
            full = counts >= full_count  # a complete support: the summed density is the volume there
            offset = rho[full] - summed[full]  # carried (or summed) minus summed, in rho0
            interior.append((float(full.mean()), float(summed[full].mean()), float(np.percentile(summed[full], 5)),
                             float(offset.mean()), float(np.percentile(offset, 95))))
    except Exception as exc:  # an unstable run: keep what it measured
        status = f"stopped: {str(exc).splitlines()[0]}"
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    speed = sim.frame().point_data["speed"]
    steps = max(sim.stats.steps, 1)
    return {
        "case": name, "tree": str(REPO), "device": device, "overrides": CASES[name], "status": status, "particles": sim.particle_count, "frames": len(peak),
        "sim_time_s": float(sim.time), "steps": sim.step_count, "mean_dt_ms": 1e3 * float(sim.time) / max(sim.step_count, 1),
        "iterations_per_step": sim.stats.pressure_iterations / steps, "wall_s": wall, "cpu_s": cpu,
        "wall_s_per_sim_s": wall / max(float(sim.time), 1e-9),
        "mean_compression": float(np.mean(mean_compression)) if mean_compression else None,
        "max_mean_compression": float(np.max(mean_compression)) if mean_compression else None,
        "peak_density_ratio": float(np.max(peak)) if peak else None,
        "summed_mean_compression": float(np.mean(summed_compression)) if summed_compression else None,
        "summed_max_mean_compression": float(np.max(summed_compression)) if summed_compression else None,
        "summed_peak_density_ratio": float(np.max(summed_peak)) if summed_peak else None,
        "full_support_count": full_count,
        "interior_per_frame": [dict(zip(("share", "summed_mean", "summed_p5", "offset_mean", "offset_p95"), f)) for f in interior],
        "final_max_speed": float(speed.max()),
    }


def _gpu_name() -> str | None:
    import warp as wp
    try:
        return wp.get_device("cuda").name
    except Exception:
        return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--sim-time", type=float, default=1.0)
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated, run in this order (a name may repeat)")
    ap.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    ap.add_argument("--particles", default="", help="about this many fluid particles (e.g. 1M) instead of the scene's 24,000")
    ap.add_argument("--warmup", action="store_true", help="one untimed frame of each case first (compilation, graph capture)")
    args = ap.parse_args()
    spacing_override = []
    if args.particles:
        from turbsph.pipelines.bench.common import parse_count, spacing_for_count
        spacing, _ = spacing_for_count(REPO / "sample_scenes" / "dam_break.toml", parse_count(args.particles), CONVENTIONAL)
        spacing_override = [f"particles.spacing={spacing:.6g}"]
    rows = []
    for name in args.cases.split(","):
        row = run_case(name, args.sim_time, args.device, spacing_override, args.warmup)
        rows.append(row)
        print(f"{name:24s} {row['status']:8.8s} t={row['sim_time_s']:.3f} steps={row['steps']:5d} dt={row['mean_dt_ms']:.3f} ms "
              f"it/step={row['iterations_per_step']:.2f} wall={row['wall_s']:.1f} s cpu={row['cpu_s']:.1f} s "
              f"compression={row['mean_compression']:.5f} peak={row['peak_density_ratio']:.4f} summed={row['summed_mean_compression']:.5f} "
              f"summed_peak={row['summed_peak_density_ratio']:.4f} vmax={row['final_max_speed']:.2f}", flush=True)
        last = row["interior_per_frame"][-1] if row["interior_per_frame"] else {}
        print(f"{'':24s} full support: share {last.get('share', 0):.3f}, summed mean {last.get('summed_mean', 0):.4f}, p5 "
              f"{last.get('summed_p5', 0):.4f}; carried - summed mean {last.get('offset_mean', 0):.4f}, p95 {last.get('offset_p95', 0):.4f}")
    for k, r in enumerate(rows):  # against the PCISPH run next to it in time (this VM drifts by 20 % within an hour)
        refs = [q for q in rows[:k][::-1] + rows[k + 1:] if q["case"] == "pcisph"]
        if refs and r["case"] != "pcisph":
            r["wall_ratio_to_pcisph"] = r["wall_s_per_sim_s"] / refs[0]["wall_s_per_sim_s"]
    record = {"command": "python lab/dfsph_vs_pcisph.py " + " ".join(sys.argv[1:]), "date": time.strftime("%Y-%m-%d %H:%M"),
              "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(), "python": platform.python_version()},
              "device": args.device, "gpu": _gpu_name() if args.device == "cuda" else None,
              "scene": "sample_scenes/dam_break.toml, conventional" + (f", {spacing_override[0]}" if spacing_override else ""), "rows": rows}
    Path(args.out).write_text(json.dumps(record, indent=1))
    print("wall s per simulated s over the nearest PCISPH run's:", [(r["case"], round(r["wall_ratio_to_pcisph"], 3)) for r in rows if "wall_ratio_to_pcisph" in r])


if __name__ == "__main__":
    main()
