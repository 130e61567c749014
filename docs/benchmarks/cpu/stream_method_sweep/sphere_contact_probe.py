"""The conventional stream (d = 12.5 mm, frames at 10/s), 12 frames: largest speed, particles below the floor face, the
lowest particle and the largest density per frame; extra scene overrides as arguments (e.g. "obstacles.2.center=[0.7,0.145,0.4]",
the sphere lifted 2.5 cm off the floor). Run from the repository root."""
import sys, numpy as np
REPO = __import__("pathlib").Path(__file__).resolve().parents[4]
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation
C=['turbulence.hermite=false','turbulence.large.k=0','turbulence.normal.k=0','turbulence.small.k=0']
sim=Simulation(load_scene(REPO / "sample_scenes" / "stream.toml", ['particles.spacing=0.0125','output.frame_rate=10','output.frames=100',*C, *sys.argv[1:]]),device='cpu')
worst=(0,0,None)
for k in range(12):
    sim.advance_frame(); f=sim.frame(); sp=f.point_data['speed']; y=f.positions[:,1]
    print(f"t={f.time:.1f} n={len(sp)} vmax={sp.max():.1f} below_floor={(y<0).sum()} below_half_d={(y<-0.00625).sum()} y_min={y.min():.4f} rho_max={f.point_data['density'].max():.0f}", flush=True)
