import sys, numpy as np
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
sets = ["solver.method=pcisph", "particles.spacing=0.01", "output.frame_rate=20", *sys.argv[1:]]
sim = Simulation(load_scene("sample_scenes/hydrostatic.toml", sets), device="cpu")
for k in range(int(6)):
    sim.advance_frame()
    f = sim.frame(); y = f.positions[:, 1]; p = f.point_data["pressure"]; rho = f.point_data["density"]
    H = np.sort(y)[-int(0.05*len(y)):].mean() + 0.005
    prof = []
    for lo in np.arange(0.0, 0.4, 0.05):
        m = (y >= lo) & (y < lo + 0.05)
        prof.append((round(float(p[m].mean())), round(float(1000*9.81*(H - y[m]).mean()))))
    print(f"t={sim.time:.2f} it/step={sim.pressure.last[0]} mean|u|={1e3*f.point_data['speed'].mean():.1f} mm/s rho mean {rho.mean():.1f} max {rho.max():.1f}", prof, flush=True)
