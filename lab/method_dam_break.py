"""The paper's method on the dam break over a long run: energy budget, kinetic energy and enstrophy per scale (CPU).

    python lab/method_dam_break.py docs/benchmarks/cpu/method_dam_break.json [--spacing 0.04] [--time 10] [--variants a,b,c]
        [--scene stream.toml]

A variant is a name below or "epsilon=E" (on vortex cores at that epsilon). --scene runs another sample scene with its own
method settings (the stream: emitted water gains energy, so E / E0 means nothing there; the speeds and enstrophies do).

sample_scenes/dam_break.toml (PCISPH, its method: Hermite u_t, k_L 0.5, k_N 1, k_S 0.05, epsilon 0.1) at a coarser spacing,
one frame per 0.1 s, per variant: conventional (Hermite off, every k = 0), Eq. 6 everywhere (as the paper writes it), and on
vortex cores (the default). Per frame: E = kinetic + gravitational potential energy (floor datum), E / E0 (a dam break can
only lose energy: max E / E0 > 1 is energy the confinement made; the method issue's target is <= 1.005), kinetic energy,
mean and largest speed, the share of particles faster than 0.1 m/s (water that has not settled), each scale's enstrophy
sum |omega|^2 m / rho of its carried vorticity, and the resolved enstrophy of the velocity field itself (the corrected SPH
curl of Eq. 3 of every variant, conventional included: what the method changes in the flow). Prints a summary; writes
every frame.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

import warp as wp

from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
from turbsph.solver.neighbors import slot_gradients
from turbsph.solver.turbulence.vorticity import vorticity_walk

REPO = Path(__file__).resolve().parents[1]
CONVENTIONAL = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0"]
VARIANTS = {"conventional": CONVENTIONAL, "everywhere": ['turbulence.confine="everywhere"'], "vortex_cores": ['turbulence.confine="vortex_cores"'],
            "vortex_cores_unbounded": ['turbulence.confine="vortex_cores"', "turbulence.rotation_speed_bound=false"],
            "no_small_scale": ['turbulence.confine="vortex_cores"', "turbulence.small.k=0"]}


def overrides(name: str) -> list[str]:
    if name.startswith("epsilon="):
        return ['turbulence.confine="vortex_cores"', f"turbulence.{name}"]
    return VARIANTS[name]


def resolved_enstrophy(sim) -> float:
    """sum_i |curl u|_i^2 V_i of the particles' velocity at the frame, the corrected SPH curl (Eq. 3) on fresh lists
    (the next step builds its own lists first, so this changes nothing that follows)."""
    s, n, b = sim.state, sim.state.count, sim.boundary
    sim._neighbors()
    omega = wp.zeros(s.capacity, dtype=wp.vec3, device="cpu")
    wp.launch(vorticity_walk(False, True, False), dim=n,
              inputs=[s.x, s.u, s.rho, sim.fluid_nb.lists, b.x, b.psi, b.velocity, b.lists, slot_gradients(), sim.params,
                      None, None, None, omega, None, None, None, 0.0, 0.0], device="cpu")
    w = omega.numpy()[:n].astype(np.float64)
    return float(((w**2).sum(axis=1) * sim.model.mass / s.rho.numpy()[:n].astype(np.float64)).sum())


def run(name: str, spacing: float, t_end: float, scene_file: str = "dam_break.toml") -> dict:
    frames = int(round(t_end * 10))
    scene = load_scene(REPO / "sample_scenes" / scene_file,
                       [f"particles.spacing={spacing!r}", f"output.frames={frames}", "output.frame_rate=10", *overrides(name)])
    sim = Simulation(scene, device="cpu")
    m, g = sim.model.mass, np.asarray(scene.gravity, dtype=np.float64)
    floor = np.asarray(scene.domain.lo, dtype=np.float64)

    def row(f) -> dict:
        u = f.point_data["velocity"].astype(np.float64)
        x = f.positions.astype(np.float64)
        kinetic = 0.5 * m * float((u * u).sum())
        potential = -m * float(((x - floor) @ g).sum())
        speed = np.linalg.norm(u, axis=1)
        if len(speed) == 0:  # an emitter scene's first frame
            speed = np.zeros(1)
        out = {"time": f.time, "particles": len(x), "kinetic": kinetic, "total": kinetic + potential, "mean_speed": float(speed.mean()),
               "max_speed": float(speed.max()), "share_above_0.1_m_per_s": float((speed > 0.1).mean()), "resolved_enstrophy": resolved_enstrophy(sim)}
        volume = m / f.point_data["density"].astype(np.float64)
        for scale in ("large", "normal", "small"):
            w = f.point_data.get(f"vorticity_{scale}")
            if w is not None:
                out[f"enstrophy_{scale}"] = float(((w.astype(np.float64) ** 2).sum(axis=1) * volume).sum())
        return out

    rows = [row(sim.frame())]
    t0 = time.perf_counter()
    for _ in range(frames):
        sim.advance_frame()
        rows.append(row(sim.frame()))
    e0 = rows[0]["total"] if rows[0]["total"] != 0.0 else float("nan")  # an emitter scene starts empty
    for r in rows:
        r["energy_ratio"] = r["total"] / e0
    return {"variant": name, "overrides": overrides(name), "particles": sim.particle_count, "spacing": spacing, "steps": sim.step_count,
            "wall_seconds": time.perf_counter() - t0, "max_energy_ratio": max(r["energy_ratio"] for r in rows[1:]), "frames": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--spacing", type=float, default=0.04)
    ap.add_argument("--time", type=float, default=10.0)
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated names, or epsilon=E")
    ap.add_argument("--scene", default="dam_break.toml", help="a sample scene (default dam_break.toml)")
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    results = []
    for name in args.variants.split(","):
        r = run(name, args.spacing, args.time, args.scene)
        results.append(r)
        f = r["frames"]
        at = {t: min(f, key=lambda x: abs(x["time"] - t)) for t in (1.0, 3.0, args.time)}
        print(f"{name:13} {r['particles']} particles, {r['steps']} steps, {r['wall_seconds']:.0f} s; max E/E0 {r['max_energy_ratio']:.4f}; "
              + "; ".join(f"t={t:g}: KE {x['kinetic']:.3g} J, mean |u| {1e3 * x['mean_speed']:.0f} mm/s, resolved enstrophy {x['resolved_enstrophy']:.3g}"
                           for t, x in at.items()), flush=True)
        record = {"case": f"{args.scene} at d = {args.spacing} m, {args.time} s", "commit": commit, "machine": platform.platform(),
                  "cpu_count": os.cpu_count(), "date": time.strftime("%Y-%m-%d"), "results": results}
        Path(args.out).write_text(json.dumps(record, indent=1) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
