import sys, numpy as np
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
dens = sys.argv[1]
over = ["particles.spacing=0.025", "output.frames=40", f"solver.pcisph.density={dens}"]
sim = Simulation(load_scene("sample_scenes/stream.toml", over), device="cpu")
for k in range(40):
    sim.advance_frame()
    f = sim.frame()
    sp = f.point_data["speed"]; i = int(np.argmax(sp))
    off = sim.pressure.surface_offset.numpy()[:sim.state.count] if sim.pressure.surface_offset is not None else np.zeros(1)
    print(k, f"vmax {sp.max():.2f} at {f.positions[i].round(3)} rho {f.point_data['density'][i]:.0f} steps {sim.step_count} offmax {off.max():.0f} n_off {(off>0).sum()}", flush=True)
