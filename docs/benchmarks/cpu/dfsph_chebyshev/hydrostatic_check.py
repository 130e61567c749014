"""The suite's DFSPH hydrostatic check (tests/test_validation.py: the sample tank, surface-carried density, 1.5 s, layer
means over the last 1 s) under plain Jacobi and the Chebyshev semi-iteration at the default and tighter density
tolerances: largest layer error and slope error (fractions of rho0 g H), largest speed [m/s], wall seconds. Run from the
repository root; writes hydrostatic_check.json beside this file."""
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(REPO / "tests"))
import validation_cases as vc  # noqa: E402

VARIANTS = {"plain, 0.1 % (the defaults before)": ["solver.dfsph.chebyshev=0", "solver.dfsph.max_density_error=1e-3"],
            "chebyshev 0.9": ["solver.dfsph.chebyshev=0.9", "solver.dfsph.max_density_error=1e-3"],
            "chebyshev 0.9, tolerance 5e-4": ["solver.dfsph.chebyshev=0.9", "solver.dfsph.max_density_error=5e-4"],
            "chebyshev 0.9, tolerance 3e-4": ["solver.dfsph.chebyshev=0.9", "solver.dfsph.max_density_error=3e-4"]}
rows = []
for name, extra in VARIANTS.items():
    t0 = time.perf_counter()
    r = vc.run_hydrostatic("dfsph", ["output.frames=15", "solver.dfsph.density=surface_carried", *extra], average_frames=10)
    rows.append({"variant": name, "overrides": extra, "bin_error_max": r["bin_error_max"], "slope_error": r["slope_error"],
                 "max_speed": r["max_speed"], "wall_seconds": round(time.perf_counter() - t0, 1)})
    print(rows[-1], flush=True)
(Path(__file__).parent / "hydrostatic_check.json").write_text(json.dumps(rows, indent=1))
