"""The SSV filter (Eq. 10, h_e = 2H): the three-pass form over the H lists against the direct walk over h_e (CPU).

    python lab/ssv_filter.py docs/benchmarks/cpu/ssv_filter.json [--dam-time 0.4] [--repeats 10]

Four groups, every number into the record with the machine and the commit:
  transfer   the continuous transfer functions T(k) of S(h_e) = (1 - (r/h_e)^2)^3 and of the three-pass composite
             K * K, K = (1 - (r/R)^2)^n, R = h_e/2, for n = 1/4 (the shipped weight: second moments equal) and n = 3
             (S's own shape per pass, the obvious choice), over the resolved kH in (0, 2 pi] (H = 2d);
  lattice    a fully periodic 24^3 lattice (H = 2d) carrying u = (sin k y, 0, 0) for k = 1..12 (the box is 2 pi):
             the amplitude of u' from each form, whose exact continuous value is alpha (1 - T(k));
  dam_break  the 24k dam break (sample_scenes/dam_break.toml, conventional) run to --dam-time, then both forms on the
             same state: relative L2 difference of u', tau and omega_S (Eq. 11; it carries |div tau|) over all particles, and the
             correlation of omega_S;
  cost       each form's launch on that state, alternated --repeats times (ms per call, one CPU thread per launch).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import warp as wp

REPO = Path(__file__).resolve().parents[1]

from turbsph.solver.scene import load_scene  # noqa: E402
from turbsph.solver.simulation import Simulation  # noqa: E402
from turbsph.solver.turbulence.ssv import ssv_filter_velocity, three_pass_filter  # noqa: E402
from turbsph.solver.neighbors import slot_gradients  # noqa: E402
from turbsph.solver.turbulence.vorticity import vorticity_walk  # noqa: E402

SCENES = REPO / "sample_scenes"
ALPHA = 0.4


def transfer(weight, radius: float, k: np.ndarray) -> np.ndarray:
    """Continuous 3D transfer function of a radial filter weight(q), q = r / radius (normalised to 1 at k = 0)."""
    r = np.linspace(0.0, radius, 4001)
    w = weight(r / radius)
    norm = np.trapezoid(w * r**2, r)
    return np.array([np.trapezoid(w * np.sinc(kk * r / np.pi) * r**2, r) for kk in k]) / norm


def lattice_transfer(weight, radius: float, k: np.ndarray, direction: np.ndarray, d: float) -> np.ndarray:
    """Transfer function of a Shepard filter over a simple-cubic lattice of spacing d (its neighbour offsets)."""
    g = np.arange(-8, 9) * d
    offsets = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    q = np.linalg.norm(offsets, axis=1) / radius
    w = np.where(q < 1.0, weight(np.clip(q, 0.0, 1.0)), 0.0)
    phase = offsets @ (direction / np.linalg.norm(direction))
    return np.array([(w * np.cos(kk * phase)).sum() / w.sum() for kk in k])


VARIANTS = ((3, 1.5), (2, 0.25), (2, 3.0), (4, 3.0))  # (passes, exponent n of K); the first is the shipped form


def transfer_group() -> list[dict]:
    H = 1.0
    k = np.linspace(1e-3, 2.0 * np.pi / H, 600)
    k_lattice = np.arange(1, 13) * np.pi / 6  # the lattice group's waves: kH = m pi / 6
    poly6 = lambda q: (1 - q**2) ** 3  # noqa: E731
    ref = transfer(poly6, 2 * H, k)
    ref_lattice = {name: lattice_transfer(poly6, 2 * H, k_lattice, np.array(v), 0.5 * H) for name, v in (("axis", (0, 1.0, 0)), ("diagonal", (1.0, 1, 1)))}
    rows = []
    for passes, n in VARIANTS:
        weight = lambda q, n=n: np.clip(1 - q**2, 0, None) ** n  # noqa: E731
        composite = transfer(weight, H, k) ** passes
        up_ref, up = 1 - ref, 1 - composite
        row = {"group": "transfer", "passes": passes, "exponent": n, "second_moment_ratio": passes * (1 / (2 * n + 5)) / (4 / 11),
               "continuum_max_abs_transfer_difference": float(np.abs(composite - ref).max()),
               "continuum_u_prime_relative_difference": [float(np.min(up / up_ref - 1)), float(np.max(up / up_ref - 1))]}
        for name, v in (("axis", (0, 1.0, 0)), ("diagonal", (1.0, 1, 1))):
            lat = lattice_transfer(weight, H, k_lattice, np.array(v), 0.5 * H) ** passes
            rel = (1 - lat) / (1 - ref_lattice[name]) - 1
            row[f"lattice_{name}_u_prime_relative_difference"] = [float(rel.min()), float(rel.max())]
        rows.append(row)
        print(f"transfer P={passes} n={n}: second moment x{row['second_moment_ratio']:.3f}; continuum u' "
              f"{100 * row['continuum_u_prime_relative_difference'][0]:+.1f}..{100 * row['continuum_u_prime_relative_difference'][1]:+.1f} %; lattice axis "
              f"{100 * row['lattice_axis_u_prime_relative_difference'][0]:+.1f}..{100 * row['lattice_axis_u_prime_relative_difference'][1]:+.1f} %, diagonal "
              f"{100 * row['lattice_diagonal_u_prime_relative_difference'][0]:+.1f}..{100 * row['lattice_diagonal_u_prime_relative_difference'][1]:+.1f} %", flush=True)
    return rows


def filters(sim, he: float, form: str, out: dict) -> None:
    """Run one filter form on the simulation's current state into out['up'], out['tau']."""
    s, n = sim.state, sim.state.count
    if form == "direct":
        wp.launch(ssv_filter_velocity, n, inputs=[sim.fluid_nb.grid.view, s.x, s.u, sim.params, sim.fluid_nb.use_images, he, ALPHA,
                                                  out["up"], out["tau"]], device="cpu")
    else:
        three_pass_filter(lambda kernel, dim, inputs: wp.launch(kernel, dim, inputs=inputs, device="cpu"), n, s.x, s.u, sim.fluid_nb.lists,
                          sim.params, 0.5 * he, ALPHA, out["means"], out["up"], out["tau"])


def evaluate(sim, form: str) -> dict:
    """u', tau (the filter) and omega_S (the fused walk: |div tau| curl u', Eq. 11) of one form on the current state, as numpy."""
    cap, n = sim.state.capacity, sim.state.count
    z3 = lambda: wp.zeros(cap, dtype=wp.vec3, device="cpu")  # noqa: E731
    out = {"up": z3(), "tau": wp.zeros(cap, dtype=wp.mat33, device="cpu"), "w": z3(), "means": [[z3(), z3(), z3()], [z3(), z3(), z3()]]}
    filters(sim, 2 * sim.model.support, form, out)
    b = sim.boundary
    wp.launch(vorticity_walk(False, False, True), dim=n,
              inputs=[sim.state.x, sim.state.u, sim.state.rho, sim.fluid_nb.lists, b.x, b.psi, b.velocity, b.lists, slot_gradients(), sim.params,
                      out["tau"], out["up"], None, None, out["w"], None, None, 0.0, 0.0], device="cpu")
    r = {k: out[k].numpy()[:n].astype(np.float64) for k in ("up", "tau", "w")}
    r["w_mag"] = np.linalg.norm(r["w"], axis=1)
    return r


def rel_l2(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-30))


def lattice_group() -> list[dict]:
    scene = load_scene(SCENES / "taylor_green_3d.toml", ["initial_flow.amplitude=0.0"])
    sim = Simulation(scene, device="cpu")
    sim._neighbors()
    sim._density()
    n, H = sim.state.count, sim.model.support
    x = sim.state.x.numpy()[:n].astype(np.float64)
    rows = []
    kk = np.linspace(1e-3, 2 * np.pi / H, 2000)
    t_ref = transfer(lambda q: (1 - q**2) ** 3, 2 * H, kk)
    t_three = transfer(lambda q: np.clip(1 - q**2, 0, None) ** 1.5, H, kk) ** 3
    for m in range(1, 13):
        u = np.zeros((sim.state.capacity, 3), np.float32)
        u[:n, 0] = np.sin(m * x[:, 1])
        sim.state.u.assign(u)
        basis = np.sin(m * x[:, 1])
        amp = {}
        for form in ("direct", "three_pass"):
            r = evaluate(sim, form)
            amp[form] = float(r["up"][:, 0] @ basis / (basis @ basis))
        row = {"group": "lattice", "k": m, "kH": m * H, "u_prime_amplitude_direct": amp["direct"], "u_prime_amplitude_three_pass": amp["three_pass"],
               "continuous_direct": float(ALPHA * (1 - np.interp(m, kk, t_ref))), "continuous_three_pass": float(ALPHA * (1 - np.interp(m, kk, t_three)))}
        row["relative_difference"] = (amp["three_pass"] - amp["direct"]) / amp["direct"]
        rows.append(row)
        print(f"lattice k={m:2d} kH={m * H:.2f}: u' amplitude direct {amp['direct']:.4f} three-pass {amp['three_pass']:.4f} "
              f"({100 * row['relative_difference']:+.1f} %); continuous {row['continuous_direct']:.4f} / {row['continuous_three_pass']:.4f}", flush=True)
    return rows


def dam_break_group(t_end: float, repeats: int) -> list[dict]:
    scene = load_scene(SCENES / "dam_break.toml", ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0",
                                                   f"output.frame_rate={1.0 / t_end}", "output.frames=1"])
    sim = Simulation(scene, device="cpu")
    t0 = time.perf_counter()
    sim.advance_frame()
    print(f"dam break to t = {t_end} s: {time.perf_counter() - t0:.0f} s wall, {sim.state.count} particles", flush=True)
    sim._neighbors()
    sim._density()
    res = {form: evaluate(sim, form) for form in ("direct", "three_pass")}
    d, t = res["direct"], res["three_pass"]
    row = {"group": "dam_break", "time": t_end, "particles": int(sim.state.count),
           "u_prime_rel_l2": rel_l2(t["up"], d["up"]), "tau_rel_l2": rel_l2(t["tau"], d["tau"]),
           "omega_small_rel_l2": rel_l2(t["w"], d["w"]),
           "omega_small_correlation": float(np.corrcoef(t["w"].ravel(), d["w"].ravel())[0, 1]),
           "omega_small_mean_magnitude": {"direct": float(d["w_mag"].mean()), "three_pass": float(t["w_mag"].mean())},
           "u_prime_rms": {"direct": float(np.sqrt((d["up"] ** 2).sum(1).mean())), "three_pass": float(np.sqrt((t["up"] ** 2).sum(1).mean()))}}
    counts = sim.fluid_nb.lists.count.numpy()[: sim.state.count]
    interior = counts >= 0.95 * np.median(counts)  # a full neighbourhood: away from the free surface and the walls
    for name, mask in (("interior", interior), ("surface_and_walls", ~interior)):
        row[name] = {"particles": int(mask.sum()), "u_prime_rel_l2": rel_l2(t["up"][mask], d["up"][mask]),
                     "tau_rel_l2": rel_l2(t["tau"][mask], d["tau"][mask]), "omega_small_rel_l2": rel_l2(t["w"][mask], d["w"][mask])}
    print(json.dumps(row), flush=True)
    # cost: each form's filter launches alone, alternated
    cap = sim.state.capacity
    z3 = lambda: wp.zeros(cap, dtype=wp.vec3, device="cpu")  # noqa: E731
    out = {"up": z3(), "tau": wp.zeros(cap, dtype=wp.mat33, device="cpu"), "means": [[z3(), z3(), z3()], [z3(), z3(), z3()]]}
    times = {"direct": [], "three_pass": []}
    for _ in range(repeats):
        for form in ("direct", "three_pass"):
            wp.synchronize()
            t0 = time.perf_counter()
            filters(sim, 2 * sim.model.support, form, out)
            wp.synchronize()
            times[form].append(1e3 * (time.perf_counter() - t0))
    cost = {"group": "cost", "particles": int(sim.state.count), "ms_per_call": {f: float(np.median(v)) for f, v in times.items()},
            "ms_all": times}
    cost["speedup"] = cost["ms_per_call"]["direct"] / cost["ms_per_call"]["three_pass"]
    print(f"cost at {sim.state.count} particles: direct {cost['ms_per_call']['direct']:.1f} ms, three-pass "
          f"{cost['ms_per_call']['three_pass']:.1f} ms ({cost['speedup']:.2f}x)", flush=True)
    return [row, cost]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--dam-time", type=float, default=0.4)
    ap.add_argument("--repeats", type=int, default=10)
    a = ap.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    rows = transfer_group() + lattice_group() + dam_break_group(a.dam_time, a.repeats)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"machine": platform.processor() or platform.machine(), "cpus": __import__("os").cpu_count(),
                                 "commit": commit, "alpha": ALPHA, "rows": rows}, indent=1))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
