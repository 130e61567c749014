"""The paper's method on laminar known answers: plane Poiseuille (20 layers, Re 20) and the 2D Taylor-Green vortex (Re 100,
L/40), conventional against the full method with Eq. 6 everywhere (as the paper writes it) and on vortex cores (CPU).

    python lab/method_laminar.py docs/benchmarks/cpu/method_laminar.json [--variants conventional,everywhere,vortex_cores,vortex_cores_unbounded]

The full method is the dam break's: Hermite u_t, k_N = 1, k_S = 0.05, k_L = 0.5, epsilon = 0.1. Prints each row; writes
every row with the commit. The method issue's target: each error within 2 points of the conventional solver's.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
import time
from pathlib import Path

from turbsph.pipelines import validation as v

REPO = Path(__file__).resolve().parents[1]
METHOD = ["turbulence.hermite=true", "turbulence.epsilon=0.1", "turbulence.normal.k=1.0", "turbulence.small.k=0.05", "turbulence.large.k=0.5"]
VARIANTS = {"conventional": [], "method, Eq. 6 everywhere": METHOD + ['turbulence.confine="everywhere"'],
            "method, vortex cores": METHOD + ['turbulence.confine="vortex_cores"'],
            "method, vortex cores, no rotation-speed bound": METHOD + ['turbulence.confine="vortex_cores"', "turbulence.rotation_speed_bound=false"],
            "Hermite only": ["turbulence.hermite=true"],
            "normal scale only (k_N 1)": ["turbulence.epsilon=0.1", "turbulence.normal.k=1.0"],
            "small scale only (k_S 0.05)": ["turbulence.epsilon=0.1", "turbulence.small.k=0.05"],
            "large scale only (k_L 0.5)": ["turbulence.epsilon=0.1", "turbulence.large.k=0.5"]}
SHORT = dict(zip(("conventional", "everywhere", "vortex_cores", "vortex_cores_unbounded", "hermite_only", "normal_only", "small_only", "large_only"), VARIANTS))


def main(out: str, names=("conventional", "everywhere", "vortex_cores")) -> None:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True, cwd=REPO).stdout.strip())
    rows = []
    n = 40
    d = 1.0 / n
    tgv = [f"particles.spacing={d!r}", f"domain.hi=[1.0, 1.0, {5 * d!r}]", f"fluid_blocks.0.hi=[1.0, 1.0, {5 * d!r}]", "output.frame_rate=10"]
    for name, overrides in ((SHORT[k], VARIANTS[SHORT[k]]) for k in names):
        t0 = time.perf_counter()
        r = v.run_poiseuille(v.poiseuille_overrides(0.05) + overrides, warmup=True)
        rows.append({"case": "poiseuille 20 layers", "variant": name, "l2_end": r["l2_end"], "umax_error_end": r["umax_error_end"],
                     "steps": r["steps"], "wall_seconds": time.perf_counter() - t0})
        print(rows[-1], flush=True)
        t0 = time.perf_counter()
        r = v.run_taylor_green(tgv + overrides, t_end=0.5, warmup=True)
        rows.append({"case": "taylor-green 2d L/40", "variant": name, "decay_rate_error": r["decay_rate_error"], "decay_rate": r["decay_rate"],
                     "decay_rate_analytic": r["decay_rate_analytic"], "ke_error_end": r["ke_error_end"], "l1_end": r["l1_end"],
                     "steps": r["steps"], "wall_seconds": time.perf_counter() - t0, "times": r["times"], "ke_ratio": r["ke_ratio"]})
        print({k: x for k, x in rows[-1].items() if k not in ("times", "ke_ratio")}, flush=True)
    record = {"commit": commit + ("+dirty" if dirty else ""), "machine": platform.platform(), "cpu_count": __import__("os").cpu_count(),
              "date": time.strftime("%Y-%m-%d"), "rows": rows}
    Path(out).write_text(json.dumps(record, indent=1) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="method_laminar.json")
    ap.add_argument("--variants", default="conventional,everywhere,vortex_cores", help=f"comma-separated, of {', '.join(SHORT)}")
    a = ap.parse_args()
    main(a.out, a.variants.split(","))
