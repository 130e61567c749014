import sys, numpy as np
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
method = sys.argv[1]
sets = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0", f"solver.method={method}",
        f"solver.{method}.density=surface_carried", "output.frames=200"]
sim = Simulation(load_scene("sample_scenes/dam_break.toml", sets), device="cpu")
rate = sim.scene.output.frame_rate
for k in range(int(5 * rate)):
    try:
        sim.advance_frame()
    except Exception as e:
        print("stopped", str(e).splitlines()[0]); break
    if (k + 1) % int(rate / 2) == 0:
        f = sim.frame(); sp = f.point_data["speed"]
        print(f"{method} t={sim.time:.1f} steps={sim.step_count} vmax={sp.max():.2f} mean={sp.mean():.3f} rho max {f.point_data['density'].max():.0f}", flush=True)
