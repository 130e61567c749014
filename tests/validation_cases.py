"""Shared runners for the accuracy cases (used by tests and by the benchmarks)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from solver.scene import load_scene
from solver.simulation import Simulation

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "sample_scenes"
VALIDATION = REPO.parent / "shared" / "validation"


def run_hydrostatic(method: str, overrides=(), average_frames: int = 5) -> dict:
    """Settle the hydrostatic tank; compare the bulk pressure with rho0 g (H - y)."""
    scene = load_scene(SCENES / "hydrostatic.toml", [f"solver.method={method}", *overrides])
    sim = Simulation(scene, device="cpu")
    ids0 = np.sort(sim.frame().point_data["id"])
    d = scene.particles.spacing
    rho0, g = scene.fluid.rest_density, 9.81
    prof = []
    ymins = []
    for k in range(scene.output.frames):
        sim.advance_frame()
        f = sim.frame()
        ymins.append(f.positions.min(axis=0))
        if k >= scene.output.frames - average_frames:
            prof.append(f)
    last = prof[-1]
    # free surface: top particle layer + d/2, averaged over the top 1% of particles
    y_all = np.concatenate([f.positions[:, 1] for f in prof])
    p_all = np.concatenate([f.point_data["pressure"] for f in prof])
    top = np.sort(last.positions[:, 1])[-max(1, len(last.positions) // 20):].mean() + 0.5 * d
    bulk = (y_all > 2 * d) & (y_all < top - 2 * d)
    edges = np.arange(2 * d, top - 2 * d + 1e-9, 2 * d)
    idx = np.digitize(y_all[bulk], edges)
    ys, ps = [], []
    for b in range(1, len(edges)):
        sel = idx == b
        if sel.sum() > 10:
            ys.append(y_all[bulk][sel].mean())
            ps.append(p_all[bulk][sel].mean())
    ys, ps = np.array(ys), np.array(ps)
    analytic = rho0 * g * (top - ys)
    slope = np.polyfit(ys, ps, 1)[0]
    x_all = np.stack([f.positions for f in prof])
    lo, hi = np.array(scene.domain.lo), np.array(scene.domain.hi)
    return {
        "bin_error_max": float(np.max(np.abs(ps - analytic)) / (rho0 * g * top)),
        "bin_error_mean": float(np.mean(np.abs(ps - analytic)) / (rho0 * g * top)),
        "slope_error": float(abs(slope / (-rho0 * g) - 1.0)),
        "inside": bool(((x_all[..., :2] >= lo[:2] - 1e-6) & (x_all[..., :2] <= hi[:2] + 1e-6)).all()),
        "ids_kept": bool(np.array_equal(np.sort(last.point_data["id"]), ids0)),
        "particles": sim.particle_count,
        "mass": sim.model.mass * sim.particle_count,
        "max_speed": float(last.point_data["speed"].max()),
    }


def load_surge_front() -> dict[str, np.ndarray]:
    series: dict[str, list] = {}
    with open(VALIDATION / "dam_break_surge_front.csv") as fh:
        rows = [r for r in fh if not r.startswith("#")]
    for row in csv.DictReader(rows):
        series.setdefault(row["series"], []).append((float(row["T"]), float(row["Z"])))
    return {k: np.array(v) for k, v in series.items()}


def run_surge_front(overrides=(), t_max: float = 2.8) -> dict:
    """2D dam break (Koshizuka & Oka geometry): front x/a against T = t sqrt(2g/a)."""
    scene = load_scene(SCENES / "dam_break_2d_ko.toml", list(overrides))
    a = scene.fluid_blocks[0].hi[0] - scene.fluid_blocks[0].lo[0]
    g = 9.81
    scale = math.sqrt(2 * g / a)
    sim = Simulation(scene, device="cpu")
    d = scene.particles.spacing
    ts, zs = [0.0], [1.0]
    while sim.frame_index < scene.output.frames and ts[-1] < t_max:
        sim.advance_frame()
        f = sim.frame()
        ts.append(f.time * scale)
        zs.append((f.positions[:, 0].max() + 0.5 * d) / a)
    ts, zs = np.array(ts), np.array(zs)
    ref = load_surge_front()
    out = {"T": ts.tolist(), "Z": zs.tolist()}
    for name, data in ref.items():
        sel = (data[:, 0] <= ts[-1]) & (data[:, 0] > 0)
        z_sim = np.interp(data[sel, 0], ts, zs)
        out[name] = float(np.mean(np.abs(z_sim - data[sel, 1]) / data[sel, 1]))
    return out


def run_taylor_green(overrides=(), t_end: float = 0.5) -> dict:
    """2D Taylor-Green vortex (Re 100): kinetic-energy decay and L1 velocity error against the analytic solution."""
    scene = load_scene(SCENES / "taylor_green_2d.toml", list(overrides))
    sim = Simulation(scene, device="cpu")
    nu = scene.fluid.viscosity
    U, L = scene.initial_flow.amplitude, scene.initial_flow.wavelength
    k = 2 * math.pi / L
    b = -2 * k * k * nu  # = -8 pi^2 / Re for L = 1
    m = sim.model.mass
    ke0 = 0.5 * m * (sim.frame().point_data["speed"] ** 2).sum()
    times, ratios, l1 = [0.0], [1.0], [0.0]
    while sim.time < t_end - 1e-9:
        sim.advance_frame()
        f = sim.frame()
        x, u = f.positions, f.point_data["velocity"]
        decay = math.exp(b * f.time)
        ue = -U * decay * np.cos(k * x[:, 0]) * np.sin(k * x[:, 1])
        ve = U * decay * np.sin(k * x[:, 0]) * np.cos(k * x[:, 1])
        times.append(f.time)
        ratios.append(0.5 * m * (f.point_data["speed"] ** 2).sum() / ke0)
        l1.append(float((np.abs(u[:, 0] - ue) + np.abs(u[:, 1] - ve)).mean() / (np.abs(ue) + np.abs(ve)).mean()))
    times, ratios = np.array(times), np.array(ratios)
    rate = np.polyfit(times[1:], np.log(ratios[1:]), 1)[0]
    return {
        "times": times.tolist(),
        "ke_ratio": ratios.tolist(),
        "ke_error_end": float(abs(ratios[-1] / math.exp(2 * b * times[-1]) - 1.0)),
        "decay_rate": float(rate),
        "decay_rate_analytic": 2 * b,
        "decay_rate_error": float(abs(rate / (2 * b) - 1.0)),
        "l1_end": l1[-1],
    }
