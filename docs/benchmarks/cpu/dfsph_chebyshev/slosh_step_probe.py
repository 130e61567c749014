"""DFSPH on the sloshing step (tests/data/slosh_step.toml, d = 10 mm), 2 s, plain Jacobi and the Chebyshev semi-iteration at
0.9 and 0.95: status, steps, density-solve iterations a step, largest and mean speed at 2 s, wall time (CPU; run from the
repository root: python docs/benchmarks/cpu/dfsph_chebyshev/slosh_step_probe.py ["KEY=VALUE KEY=VALUE" ...])."""
from pathlib import Path

REPO = Path(__file__).resolve().parents[4]
import sys, time, numpy as np
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation, SimulationError
# each argument is one variant: its overrides, space-separated (default: plain, 0.9, 0.95)
for extra in ([a.split() for a in sys.argv[1:]] or ([], ["solver.dfsph.chebyshev=0.9"], ["solver.dfsph.chebyshev=0.95"])):
    sc = load_scene(REPO / "tests" / "data" / "slosh_step.toml", ["solver.method=dfsph", "output.frame_rate=10", "output.frames=20",
                                                               "solver.dfsph.chebyshev=0", "solver.dfsph.max_density_error=1e-3", *extra])  # plain Jacobi at 0.1 % unless a variant says
    sim = Simulation(sc, device="cpu"); t0 = time.perf_counter(); status = "ok"; it = 0
    try:
        for _ in range(20):
            sim.advance_frame(); st = sim.reset_stats(); it += st.pressure_iterations
    except SimulationError as e:
        status = str(e)[:90]
    f = sim.frame(); sp = f.point_data["speed"]
    print(extra, status, f"t={sim.time:.2f} steps={sim.step_count} it/step={it/max(sim.step_count,1):.1f} max|u|={sp.max():.3f} mean|u|={sp.mean():.3f} wall={time.perf_counter()-t0:.0f}s", flush=True)
