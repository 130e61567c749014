"""The conventional stream at its own spacing (d = 12.5 mm, frames at 10/s): after 6 frames, every other step's largest
speed and density and where they are, until a particle passes 30 m/s (CPU; run from the repository root:
python docs/benchmarks/cpu/stream_method_sweep/conventional_spike_probe.py)."""
from pathlib import Path

REPO = Path(__file__).resolve().parents[4]
import numpy as np
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
C=['turbulence.hermite=false','turbulence.large.k=0','turbulence.normal.k=0','turbulence.small.k=0']
sim=Simulation(load_scene(REPO / "sample_scenes" / "stream.toml", ['particles.spacing=0.0125','output.frame_rate=10','output.frames=100',*C]),device='cpu')
for k in range(6):
    sim.advance_frame()
s=sim.state
prev=None
for i in range(3000):
    sim.step()
    n=s.count
    if i % 2: continue
    v=s.v_half.numpy()[:n]; sp=np.linalg.norm(v,axis=1); rho=s.rho.numpy()[:n]; x=s.x.numpy()[:n]
    j=int(np.argmax(sp)); r=int(np.argmax(rho))
    print(f"step {i} t={sim.time:.4f} dt={float(s.dt.numpy()[0])*1e3:.3f}ms vmax={sp[j]:.2f} at {np.round(x[j],3)} rho_max={rho[r]:.0f} at {np.round(x[r],3)} it={sim.pressure.last[0]}", flush=True)
    if sp[j] > 30 or sim.time > 0.72: break
