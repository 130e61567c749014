"""The SPH discretisation's numerical viscosity, c in nu_num = c |omega| H^2, from the 2D vortex records (CPU, no run).

    python lab/numerical_viscosity.py [docs/benchmarks/cpu/viscosity_check_wendland.json] [OUT.json]

The conventional solver's 2D Taylor-Green vortex (Re 100, t = 0.5; ``lab/viscosity_check.py``) decays faster than the
analytic exp(2 b t), b = -2 k^2 nu: the excess e = rate / (2 b) - 1 is a viscosity e nu the scheme adds. If that viscosity
is c |omega| H^2 locally, the energy's decay rate weighs it by the dissipation |omega|^2: the effective |omega| is
<|omega|^3> / <|omega|^2> = (4 / (3 pi))^2 * 4 = 0.7205 of the peak 2 U k for omega = 2 U k cos(kx) cos(ky) (the
flow's shape does not change as it decays), times the mean of exp(b t) over the fit's window. So
c = e nu / (0.7205 * 2 U k * mean exp(b t) * H^2). A c that is the same at two resolutions (H = 2d) supports the H^2
form. The method's confinement weight chi_nu = nu_num / (nu_num + nu) (solver/turbulence/confinement.py) uses c.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
U, L, NU = 1.0, 1.0, 0.01  # sample_scenes/taylor_green_2d.toml (Re 100)
SHAPE = (4.0 / (3.0 * math.pi)) ** 2 * 4.0  # <|cc|^3> / <|cc|^2> for cc = cos(kx) cos(ky)


def main(src: str, out: str) -> None:
    record = json.loads(Path(src).read_text())
    k = 2 * math.pi / L
    b = -2 * k * k * NU
    rows = []
    for row in record["taylor_green_2d"]:
        n = int(row["spacing"].split("/")[1])
        support = 2.0 * L / n  # H = 2d
        t, ratio = np.array(row["times"]), np.array(row["ke_ratio"])
        rate = float(np.polyfit(t[1:], np.log(ratio[1:]), 1)[0])
        excess = rate / (2 * b) - 1.0  # > 0: the scheme dissipates more than nu
        mean_decay = float(np.mean(np.exp(b * t[1:])))
        omega_eff = SHAPE * 2 * U * k * mean_decay
        c = excess * NU / (omega_eff * support**2)
        rows.append({"spacing": row["spacing"], "support": support, "decay_rate": rate, "decay_rate_analytic": 2 * b, "excess": excess,
                     "omega_effective": omega_eff, "c": c})
        print(f"{row['spacing']:5}  excess decay {100 * excess:5.2f} %  nu_num {excess * NU:.3e} m^2/s  |omega|_eff {omega_eff:.2f} 1/s  c = {c:.4f}")
    mean_c = float(np.mean([r["c"] for r in rows]))
    print(f"mean c = {mean_c:.4f}")
    Path(out).write_text(json.dumps({"source": src, "case": "2D Taylor-Green, Re 100, t = 0.5, conventional WCSPH, Wendland C2, H = 2d",
                                     "rows": rows, "mean_c": mean_c}, indent=1) + "\n")
    print("wrote", out)


if __name__ == "__main__":
    args = sys.argv[1:]
    main(args[0] if args else str(REPO / "docs/benchmarks/cpu/viscosity_check_wendland.json"),
         args[1] if len(args) > 1 else str(REPO / "docs/benchmarks/cpu/numerical_viscosity.json"))
