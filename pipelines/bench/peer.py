"""Side-by-side CPU benchmark: turbsph against SPlisHSPlasH (PyPI ``pysplishsplash``) on the same dam break.

    turbsph bench peer [--cases sph_wcsph,ours_wcsph,...] [--sim-time 0.5]
        [--json FILE] [--markdown FILE] [--threshold 0.3] [--retries 2]

The scene is ``sample_scenes/dam_break.toml`` (conventional twin: turbulence off): tank
[0,1.6] x [0,1.0] x [0,0.6] m, y up, water column [0,0.4] x [0,0.8] x [0,0.6] m at 2 cm
spacing (24,000 particles), rho0 = 1000, nu = 1e-5. SPlisHSPlasH gets the same tank as an
inverted, scaled ``UnitBox.obj`` (shipped with the wheel), particleRadius 0.01 (spacing 2r),
the same column lattice (20 x 40 x 30 at cell centres), density, gravity and "Standard" viscosity
nu = 1e-5 (fluid and boundary). One difference is forced: SPlisHSPlasH's boundaries (volume maps
and Akinci particles alike) blow up when fluid particles start r = 0.01 m from a wall, as ours do
(initial density up to 3x rho0 at the corners, 100+ m/s in the first steps); its walls are moved
out by ``--wall-gap`` (default 0.02 m) on every face, so its first particles sit 3r from the wall.
All three SPlisHSPlasH solvers use Akinci 2012 boundary particles and the cubic spline; ours run their defaults
(Wendland C2; Adami's wall pressure under PCISPH and DFSPH, lattice wall volumes): not like for like in the kernel and the walls.

Each SPlisHSPlasH case runs in its own subprocess (``--child``: LD_PRELOAD of the system
libGLdispatch, OMP_NUM_THREADS=2); pysplishsplash is imported only there. A case that
crashes, runs out of time or explodes is recorded as such. Our cases run ``turbsph run``
(``turbsph.pipelines.cli``) on ``--device cpu``; their stepping time is the sum of ``timings.csv``'s
``wall_seconds`` (output excluded). SPlisHSPlasH's stepping time runs from the end of its
first step to the end of its last one (the first step, which may hold setup, is left out
of time, steps and simulated time alike). Before each run the harness waits until other
processes use less than ``--threshold`` cores; the foreign load during a run is the
machine's busy time (/proc/stat) minus the run's own CPU time; a disturbed run is repeated
up to ``--retries`` times and the least disturbed attempt is kept. Exit status 3 when a case crashed
or one of ours did not end ``ok``.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Optional, Sequence

from turbsph.solver.scene import CONVENTIONAL_OVERRIDES

from .common import (
    bad_input,
    exit_status,
    fmt,
    hardware,
    log,
    markdown_table,
    package_version,
    sample_scene,
    source_version,
    write_json,
    write_text,
)

#: the folder that holds pipelines/ and solver/ (the repository, or site-packages): the children's PYTHONPATH
CODE_ROOT = Path(__file__).resolve().parents[2]
SCENE_NAME = "dam_break.toml"
GL_DISPATCH = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"
TANK_LO, TANK_HI = (0.0, 0.0, 0.0), (1.6, 1.0, 0.6)
COLUMN_LO, COLUMN_HI = (0.0, 0.0, 0.0), (0.4, 0.8, 0.6)
RADIUS = 0.01  # SPlisHSPlasH particle radius: spacing 2r = 0.02 m, as ours
RHO0 = 1000.0
NU = 1.0e-5
CONVENTIONAL = list(CONVENTIONAL_OVERRIDES)

# SPlisHSPlasH cases. simulationMethod: 0 WCSPH, 1 PCISPH, 4 DFSPH; boundaryHandlingMethod: 0 Akinci 2012 particles
# (as ours), 2 Bender 2019 volume maps (SPlisHSPlasH's default; in this scene WCSPH blew up with them at 0.2-0.5 ms,
# PCISPH blows up with them in any scene, DFSPH started with a kick): Akinci for all three.
SPH_CASES = {
    "sph_wcsph": {"label": "SPlisHSPlasH WCSPH", "method": 0, "boundary": 0, "cfl": 0, "dt": 5.0e-4,
                  "solver": {"WCSPH": {"stiffness": 50000, "exponent": 7}}},
    "sph_wcsph_fine": {"label": "SPlisHSPlasH WCSPH, dt 0.25 ms", "method": 0, "boundary": 0, "cfl": 0, "dt": 2.5e-4,
                       "solver": {"WCSPH": {"stiffness": 50000, "exponent": 7}}},
    "sph_pcisph": {"label": "SPlisHSPlasH PCISPH", "method": 1, "boundary": 0, "cfl": 1, "dt": 1.0e-3,
                   "solver": {"PCISPH": {"minIterations": 3, "maxIterations": 100, "maxError": 0.05}}},
    "sph_dfsph": {"label": "SPlisHSPlasH DFSPH", "method": 4, "boundary": 0, "cfl": 1, "dt": 1.0e-3,
                  "solver": {"DFSPH": {"minIterations": 2, "maxIterations": 100, "maxError": 0.05, "maxIterationsV": 100,
                                       "maxErrorV": 0.1, "enableDivergenceSolver": True}}},
}
# our DFSPH at SPlisHSPlasH's DFSPH tolerances: maxError 0.05 % (mean density error), maxErrorV 0.1 % (per time step)
DFSPH_AT_THEIR_TOLERANCES = ["solver.method=dfsph", "solver.dfsph.max_density_error=0.0005", "solver.dfsph.max_divergence_error=0.001"]
PLAIN_JACOBI = ["solver.dfsph.chebyshev=0"]  # the cases recorded before the semi-iteration became the default
# Our cases: ``--set`` overrides on the scene.
OUR_CASES = {
    "ours_pcisph": {"label": "turbsph PCISPH (conventional)", "sets": CONVENTIONAL},
    "ours_wcsph": {"label": "turbsph WCSPH (conventional)", "sets": ["solver.method=wcsph"] + CONVENTIONAL},
    "ours_method": {"label": "turbsph PCISPH + turbulence method (scene default)", "sets": []},
    "ours_dfsph": {"label": "turbsph DFSPH (conventional), plain Jacobi", "sets": DFSPH_AT_THEIR_TOLERANCES + PLAIN_JACOBI + CONVENTIONAL},
    "ours_dfsph_method": {"label": "turbsph DFSPH + turbulence method, plain Jacobi", "sets": DFSPH_AT_THEIR_TOLERANCES + PLAIN_JACOBI},
    "ours_dfsph_warm": {"label": "turbsph DFSPH (conventional), plain Jacobi, warm-started at 0.5 as theirs",
                        "sets": DFSPH_AT_THEIR_TOLERANCES + PLAIN_JACOBI + ["solver.dfsph.warm_start=0.5"] + CONVENTIONAL},
    "ours_dfsph_chebyshev": {"label": "turbsph DFSPH (conventional), Chebyshev semi-iteration at 0.9",
                             "sets": DFSPH_AT_THEIR_TOLERANCES + ["solver.dfsph.chebyshev=0.9"] + CONVENTIONAL},
    "ours_dfsph_chebyshev_method": {"label": "turbsph DFSPH + turbulence method, Chebyshev semi-iteration at 0.9",
                                    "sets": DFSPH_AT_THEIR_TOLERANCES + ["solver.dfsph.chebyshev=0.9"]},
}
# back to back, each pair of like solvers next to each other
DEFAULT_CASES = ["sph_wcsph", "ours_wcsph", "sph_pcisph", "ours_pcisph", "sph_dfsph", "ours_method"]
RATIOS = [  # (ours, theirs, what)
    ("ours_wcsph", "sph_wcsph", "WCSPH vs WCSPH"),
    ("ours_wcsph", "sph_wcsph_fine", "WCSPH vs WCSPH at dt 0.25 ms"),
    ("ours_pcisph", "sph_pcisph", "PCISPH vs PCISPH"),
    ("ours_pcisph", "sph_dfsph", "our PCISPH vs their DFSPH (the bar)"),
    ("ours_method", "sph_dfsph", "our method vs their DFSPH"),
    ("ours_dfsph", "sph_dfsph", "DFSPH vs DFSPH (same tolerances)"),
    ("ours_dfsph_warm", "sph_dfsph", "DFSPH vs DFSPH (same tolerances and warm start)"),
    ("ours_dfsph_method", "sph_dfsph", "our DFSPH + method vs their DFSPH"),
    ("ours_dfsph_chebyshev", "sph_dfsph", "DFSPH vs DFSPH (same tolerances), ours with Chebyshev 0.9"),
    ("ours_dfsph_chebyshev_method", "sph_dfsph", "our DFSPH + method, Chebyshev 0.9, vs their DFSPH"),
    ("ours_method", "ours_pcisph", "method overhead on CPU (ours / ours)"),
]
EXPLODED_SPEED = 50.0  # m/s: a 0.8 m column falls at about 4 m/s
SUSPECT_SPEED = 15.0


# ---------------------------------------------------------------- machine load

def _busy_seconds() -> tuple[float, float]:
    """(busy CPU seconds over all cores, wall clock) from /proc/stat."""
    with open("/proc/stat") as fh:
        fields = [int(v) for v in fh.readline().split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    busy = sum(fields[:8]) - idle  # user nice system idle iowait irq softirq steal; guest is inside user
    return busy / os.sysconf("SC_CLK_TCK"), time.monotonic()


def _own_cpu() -> float:
    """CPU seconds of this process and its waited-for children."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def foreign_load(window: float = 2.0) -> float:
    """Cores used by other processes over ``window`` seconds."""
    b0, t0 = _busy_seconds()
    c0 = _own_cpu()
    time.sleep(window)
    b1, t1 = _busy_seconds()
    return max(0.0, (b1 - b0 - (_own_cpu() - c0)) / (t1 - t0))


def wait_quiet(threshold: float, timeout: float, log) -> dict:
    """Wait until other processes use fewer than ``threshold`` cores (at most ``timeout`` s)."""
    start = time.monotonic()
    load = foreign_load()
    while load >= threshold and time.monotonic() - start < timeout:
        log(f"  machine busy ({load:.2f} cores used by others); waiting")
        time.sleep(5.0)
        load = foreign_load()
    return {"waited_s": round(time.monotonic() - start, 1), "load_before": round(load, 3), "quiet": load < threshold}


def measured_run(cmd: Sequence[str], env: dict, timeout: float, log_path: Path) -> dict:
    """Run ``cmd`` (stdout+stderr to ``log_path``); its wall time, own cores and the foreign load meanwhile."""
    b0, t0 = _busy_seconds()
    c0 = _own_cpu()
    timed_out = False
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(list(cmd), cwd=log_path.parent, env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            rc = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
            timed_out = True
    b1, t1 = _busy_seconds()
    own = _own_cpu() - c0
    wall = t1 - t0
    return {"rc": rc, "timed_out": timed_out, "process_wall_s": round(wall, 2), "process_cores": round(own / wall, 3),
            "foreign_cores": round(max(0.0, (b1 - b0 - own) / wall), 3), "log_tail": _tail(log_path)}


def _tail(path: Path, size: int = 1500) -> str:
    """The last ``size`` bytes of a file, as text."""
    with open(path, "rb") as fh:
        fh.seek(max(0, path.stat().st_size - size))
        return fh.read().decode("utf-8", "replace")


# ---------------------------------------------------------------- SPlisHSPlasH

def unitbox_path() -> Path:
    """``data/models/UnitBox.obj`` as installed by the pysplishsplash wheel (found without importing it)."""
    files = metadata.distribution("pysplishsplash").files or []
    for f in files:
        if str(f).endswith("models/UnitBox.obj"):
            return Path(f.locate()).resolve()
    raise FileNotFoundError("UnitBox.obj not found among pysplishsplash's installed files")


def sph_scene(case: dict, unitbox: Path, wall_gap: float, tank=(TANK_LO, TANK_HI), column=(COLUMN_LO, COLUMN_HI), nu: float = NU) -> dict:
    """The SPlisHSPlasH scene (JSON dict) of one case: our water block ``column`` and fluid (kinematic viscosity ``nu``),
    our ``tank`` (lo, hi) grown by ``wall_gap`` per face (defaults: the dam break)."""
    tank_lo, tank_hi = tank
    size = [h - l + 2 * wall_gap for l, h in zip(tank_lo, tank_hi)]
    centre = [(l + h) / 2 for l, h in zip(tank_lo, tank_hi)]
    # denseMode 0 puts round(extent / 2r) - 1 particles per axis, the first one 2r inside the block: a block one
    # spacing larger, shifted by -r, gives our lattice (cell centres 0.01 .. 0.39 etc., 20 x 40 x 30 particles).
    start = [l - RADIUS for l in column[0]]
    end = [h + RADIUS for h in column[1]]
    config = {
        "particleRadius": RADIUS,
        "simulationMethod": case["method"],
        "gravitation": [0.0, -9.81, 0.0],
        "timeStepSize": case["dt"],
        "cflMethod": case["cfl"],
        "cflFactor": 1.0,
        "cflMaxTimeStepSize": 0.005 * RADIUS / 0.025,  # the earlier study's cap, scaled with r: 2 ms (= our max_dt)
        "boundaryHandlingMethod": case["boundary"],
        "enableZSort": True,
        "enablePartioExport": False,
        "enableVTKExport": False,
        "enableRigidBodyExport": False,
        "enableRigidBodyVTKExport": False,
        "enableStateExport": False,
        "enableAsyncExport": False,
        "particleAttributes": "",
    }
    config.update(case["solver"])
    return {
        "Configuration": config,
        "Materials": [{"id": "Fluid", "density0": RHO0, "viscosityMethod": 1,
                       "Standard viscosity": {"viscosity": nu, "viscosityBoundary": nu}}],
        "RigidBodies": [{"geometryFile": str(unitbox), "translation": centre, "rotationAxis": [1, 0, 0], "rotationAngle": 0,
                         "scale": size, "isDynamic": False, "isWall": True, "mapInvert": True, "mapThickness": 0.0,
                         "mapResolution": [max(1, round(s / (4 * RADIUS))) for s in size]}],
        "FluidBlocks": [{"denseMode": 0, "start": start, "end": end, "translation": [0, 0, 0], "scale": [1, 1, 1]}],
    }


def _value(obj, pid):
    """A parameter of a live pySPlisHSPlasH object, by its type."""
    kind = obj.getType(pid)
    if kind in (obj.FLOAT, obj.DOUBLE):
        return obj.getValueFloat(pid)
    if kind == obj.BOOL:
        return obj.getValueBool(pid)
    if kind in (obj.UINT8, obj.UINT16, obj.UINT32):
        return obj.getValueUInt(pid)
    if kind in (obj.INT8, obj.INT16, obj.INT32, obj.ENUM):
        return obj.getValueInt(pid)
    return None


def _parameters(obj) -> dict:
    """Every scalar parameter of a live pySPlisHSPlasH object, by name."""
    out = {}
    for pid in range(obj.numParameters()):
        try:
            value = _value(obj, pid)
        except Exception:  # a getter the binding refuses: leave it out
            continue
        if value is not None:
            out[obj.getName(pid)] = value
    return out


def child_main(scene: Path, result: Path, sim_time: float, max_wall: float, outdir: Path) -> int:
    """Subprocess entry: run one SPlisHSPlasH scene, write its timings and final state to ``result``."""
    import numpy as np
    import pysplishsplash as sph

    base = sph.Exec.SimulatorBase()
    base.init(["peer_splishsplash", "--no-gui", "--no-cache", "--stopAt", str(sim_time), "--output-dir", str(outdir), str(scene)],
              "peer_splishsplash")
    t_init = time.perf_counter()
    base.initSimulation()
    setup_s = time.perf_counter() - t_init
    sim = sph.Simulation.getCurrent()
    tm = sph.TimeManager.getCurrent()
    step = sim.getTimeStep()
    iters_id = getattr(type(step), "SOLVER_ITERATIONS", None)
    rec = {"wall": [], "cpu": [], "t": [], "dt": [], "iters": []}
    start = time.perf_counter()

    def on_step():
        now = time.perf_counter()
        rec["wall"].append(now)
        rec["cpu"].append(time.process_time())
        rec["t"].append(tm.getTime())
        rec["dt"].append(tm.getTimeStepSize())
        rec["iters"].append(step.getValueInt(iters_id) if iters_id is not None else 0)
        if now - start > max_wall:  # end the run at the current time
            base.setValueFloat(base.STOP_AT, tm.getTime())

    base.setTimeStepCB(on_step)
    base.runSimulation()
    fm = sim.getFluidModel(0)
    n = fm.numActiveParticles()
    vel = np.array([np.asarray(fm.getVelocity(i)).reshape(3) for i in range(n)], dtype=np.float64)
    pos = np.array([np.asarray(fm.getPosition(i)).reshape(3) for i in range(n)], dtype=np.float64)
    rho = np.array([fm.getDensity(i) for i in range(n)], dtype=np.float64)
    speed = np.linalg.norm(vel, axis=1)
    lo, hi = np.array(TANK_LO) - 0.05, np.array(TANK_HI) + 0.05
    boundary = []
    for b in range(sim.numberOfBoundaryModels()):
        model = sim.getBoundaryModel(b)
        boundary.append(int(model.numberOfParticles()) if hasattr(model, "numberOfParticles") else 0)
    k = len(rec["wall"])
    config = {"simulation": _parameters(sim), "time_step": _parameters(step), "fluid": _parameters(fm),
              "viscosity": _parameters(fm.getViscosityBase()) if fm.getViscosityBase() is not None else {},
              "time_step_class": type(step).__name__,
              "kernel": sim.getKernel(), "grad_kernel": sim.getGradKernel()}
    out = {
        "setup_s": setup_s, "callbacks": k,
        "first_step_s": (rec["wall"][0] - start) if k else None,
        "wall_s": (rec["wall"][-1] - rec["wall"][0]) if k > 1 else None,
        "cpu_s": (rec["cpu"][-1] - rec["cpu"][0]) if k > 1 else None,
        "steps": k - 1, "t_first": rec["t"][0] if k else None, "t_end": rec["t"][-1] if k else None,
        "dt_min": min(rec["dt"][1:]) if k > 1 else None, "dt_max": max(rec["dt"][1:]) if k > 1 else None,
        "iterations_per_step": (sum(rec["iters"][1:]) / (k - 1)) if k > 1 else None,
        "fluid_particles": int(n), "boundary_particles": boundary,
        "finite": bool(np.isfinite(vel).all() and np.isfinite(pos).all()),
        "max_speed": float(np.nanmax(speed)) if n else None,
        "max_density_ratio": float(np.nanmax(rho) / fm.getDensity0()) if n else None,
        "max_y": float(np.nanmax(pos[:, 1])) if n else None,
        "outside_tank": int(np.count_nonzero(((pos < lo) | (pos > hi)).any(axis=1))),
        "front_x": float(np.nanmax(pos[pos[:, 1] < 0.1, 0])) if n and (pos[:, 1] < 0.1).any() else None,
        "max_wall_hit": bool(k and rec["wall"][-1] - start > max_wall),
        "config": config,
    }
    result.write_text(json.dumps(out, indent=1))
    return 0


def run_sph_case(name: str, sim_time: float, work: Path, max_wall: float, wall_gap: float = 0.02, wcsph_dt: float = 5e-4) -> dict:
    """One SPlisHSPlasH case in a subprocess; its measured figures or the reason it has none."""
    case = dict(SPH_CASES[name])
    if name == "sph_wcsph":
        case["dt"] = wcsph_dt
    folder = work / name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    scene = sph_scene(case, unitbox_path(), wall_gap)
    scene_path = folder / "scene.json"
    scene_path.write_text(json.dumps(scene, indent=1))
    result_path = folder / "result.json"
    env = dict(os.environ, OMP_NUM_THREADS="2", LD_PRELOAD=GL_DISPATCH, PYTHONPATH=str(CODE_ROOT))
    cmd = [sys.executable, "-m", "turbsph.pipelines.bench.peer", "--child", str(scene_path), "--child-result", str(result_path),
           "--sim-time", repr(sim_time), "--max-wall", repr(max_wall), "--child-out", str(folder / "out")]
    proc = measured_run(cmd, env, max_wall + 180, folder / "stdout.txt")
    row = {"case": name, "label": case["label"], "tool": "SPlisHSPlasH", "wall_gap": wall_gap, "scene": scene, "process": proc}
    shutil.rmtree(folder / "out", ignore_errors=True)  # exploding runs log millions of lines there
    if proc["timed_out"] or proc["rc"] != 0 or not result_path.is_file():
        why = "timed out" if proc["timed_out"] else f"exit status {proc['rc']}" + (" (signal)" if proc["rc"] < 0 else "")
        row.update(status="crashed", error=f"{case['label']}: {why}; last output: {_last_line(proc['log_tail'])}")
        return row
    r = json.loads(result_path.read_text())
    row.update({k: v for k, v in r.items() if k != "config"})
    row["config_read_back"] = r["config"]
    row["sim_s"] = r["t_end"] - r["t_first"] if r["steps"] > 0 else 0.0
    row["particles"] = r["fluid_particles"]
    row["status"] = _status(r["finite"], r["max_speed"], r["outside_tank"], r["t_end"], sim_time, r["max_wall_hit"])
    return row


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return lines[-1][:200] if lines else "(none)"


def _status(finite: bool, vmax: Optional[float], outside: int, t_end: Optional[float], sim_time: float, capped: bool) -> str:
    """ok / suspect (stray fast particles) / exploded / capped (wall-time cap before the end)."""
    if not finite or (vmax is not None and vmax > EXPLODED_SPEED) or outside > 0:
        return "exploded"
    if capped or t_end is None or t_end < sim_time - 1e-6:
        return "capped"
    return "suspect" if vmax is not None and vmax > SUSPECT_SPEED else "ok"


# ---------------------------------------------------------------- ours

def run_our_case(name: str, sim_time: float, work: Path, max_wall: float) -> dict:
    """One turbsph case through ``turbsph run`` on the CPU; its measured figures or the reason it has none."""
    import tomllib

    case = OUR_CASES[name]
    scene_file = str(sample_scene(SCENE_NAME))
    with open(scene_file, "rb") as fh:
        frame_rate = float(tomllib.load(fh)["output"]["frame_rate"])
    frames = round(sim_time * frame_rate)
    out = work / name
    cmd = [sys.executable, "-m", "turbsph.pipelines.cli", "run", scene_file, "--device", "cpu", "--frames", str(frames),
           "--out", str(out), "--overwrite", "--quiet"]
    for s in case["sets"]:
        cmd += ["--set", s]
    env = dict(os.environ, PYTHONPATH=str(CODE_ROOT), OMP_NUM_THREADS="2")
    out.mkdir(parents=True, exist_ok=True)
    proc = measured_run(cmd, env, max_wall + 180, work / f"{name}.stdout.txt")
    row = {"case": name, "label": case["label"], "tool": "turbsph", "command": " ".join(cmd[1:]), "overrides": case["sets"],
           "frames": frames, "process": proc}
    timings, record = out / "timings.csv", out / "run.json"
    if not timings.is_file() or not record.is_file():
        row.update(status="crashed", error=f"{case['label']}: exit status {proc['rc']}; last output: {_last_line(proc['log_tail'])}")
        return row
    with open(timings, newline="") as fh:
        rows = list(csv.DictReader(fh))
    run = json.loads(record.read_text())
    steps = sum(int(r["steps"]) for r in rows)
    row.update(
        wall_s=sum(float(r["wall_seconds"]) for r in rows), steps=steps, sim_s=float(rows[-1]["time"]) if rows else 0.0,
        t_end=float(rows[-1]["time"]) if rows else 0.0, particles=run["fluid_particles"], fluid_particles=run["fluid_particles"],
        boundary_particles=[run["boundary_particles"]], exit_code=run["exit_code"], step_loop=run.get("step_loop"),
        iterations_per_step=(sum(int(r["pressure_iterations"]) for r in rows) / steps) if steps else None,
        first_frame_wall_s=float(rows[0]["wall_seconds"]) if rows else None,
        solver=run["scene"]["solver"], turbulence=run["scene"].get("turbulence"),
    )
    row.update(_our_final_state(out))
    capped = proc["timed_out"]
    row["status"] = "crashed" if run["exit_code"] not in (0,) and not row.get("finite", True) else \
        _status(row.get("finite", True), row.get("max_speed"), row.get("outside_tank", 0), row["t_end"], sim_time, capped)
    if run["exit_code"] != 0:
        row["error"] = f"{case['label']}: turbsph exit code {run['exit_code']}; last output: {_last_line(proc['log_tail'])}"
        row["status"] = "exploded" if run["exit_code"] == 3 else "crashed"
    for f in out.glob("*.vtu"):  # frames are not needed once read
        f.unlink()
    return row


def _our_final_state(out: Path) -> dict:
    """Max speed, max density / rho0, max y, particles outside the tank and front position in the last frame."""
    import numpy as np

    from turbsph.vtk_io import read_series

    try:
        series = read_series(out)
        a = series.arrays(-1)
    except (OSError, ValueError) as err:
        return {"final_state_error": str(err)}
    pos, rho = np.asarray(a["points"], float), np.asarray(a["density"], float)
    speed = np.linalg.norm(np.asarray(a["velocity"], float), axis=1)
    lo, hi = np.array(TANK_LO) - 0.05, np.array(TANK_HI) + 0.05
    low = pos[:, 1] < 0.1
    return {"finite": bool(np.isfinite(pos).all() and np.isfinite(speed).all()), "max_speed": float(speed.max()),
            "max_density_ratio": float(rho.max() / RHO0), "max_y": float(pos[:, 1].max()),
            "outside_tank": int(np.count_nonzero(((pos < lo) | (pos > hi)).any(axis=1))),
            "front_x": float(pos[low, 0].max()) if low.any() else None}


# ---------------------------------------------------------------- driver

def derived(row: dict) -> dict:
    """Wall s per simulated s, particle-steps per s and ms per step, where the row has timings."""
    wall, sim, steps, n = row.get("wall_s"), row.get("sim_s"), row.get("steps"), row.get("particles")
    if not wall or not sim or not steps or not n:
        return {}
    return {"wall_per_sim_s": wall / sim, "particle_steps_per_s": n * steps / wall, "ms_per_step": 1e3 * wall / steps,
            "mean_dt_ms": 1e3 * sim / steps}


def run_case(name: str, sim_time: float, work: Path, max_wall: float, threshold: float, retries: int, log, **sph_options) -> dict:
    """Run one case after waiting for a quiet machine; repeat a disturbed run, keep the least disturbed attempt."""
    attempts = []
    for attempt in range(retries + 1):
        quiet = wait_quiet(threshold, 300.0, log)
        if name in SPH_CASES:
            row = run_sph_case(name, sim_time, work, max_wall, **sph_options)
        else:
            row = run_our_case(name, sim_time, work, max_wall)
        row.update(derived(row), machine_before=quiet, attempt=attempt + 1)
        attempts.append(row)
        load = row["process"]["foreign_cores"]
        log(f"  {name}: {row['status']}, {row.get('wall_per_sim_s', float('nan')):.1f} wall s/sim s, foreign load {load:.2f} cores"
            + (f" ({row['error']})" if row.get("error") else ""))
        if load < threshold or row["status"] == "crashed":
            break
    best = min(attempts, key=lambda r: r["process"]["foreign_cores"])
    best["attempt_foreign_cores"] = [r["process"]["foreign_cores"] for r in attempts]
    best["disturbed"] = best["process"]["foreign_cores"] >= threshold
    return best


def ratios(rows: dict) -> list[dict]:
    """ours / theirs for wall s per simulated s and for particle-steps per s (pairs where both have numbers)."""
    out = []
    for ours, theirs, what in RATIOS:
        a, b = rows.get(ours, {}), rows.get(theirs, {})
        if "wall_per_sim_s" in a and "wall_per_sim_s" in b:
            out.append({"ours": ours, "theirs": theirs, "what": what,
                        "wall_per_sim_s_ratio": a["wall_per_sim_s"] / b["wall_per_sim_s"],
                        "particle_steps_per_s_ratio": a["particle_steps_per_s"] / b["particle_steps_per_s"]})
    return out


def markdown(result: dict) -> str:
    """The results table and the ratios, as Markdown."""
    rows = []
    for name, r in result["cases"].items():
        bnd = {0: "Akinci particles", 2: "volume maps"}.get(SPH_CASES[name]["boundary"], "?") if r["tool"] == "SPlisHSPlasH" else "Akinci particles"
        nb = "+".join(str(b) for b in r.get("boundary_particles", []) if b)
        tries = ", ".join(f"{x:.2f}" for x in r.get("attempt_foreign_cores", []))
        rows.append([r["label"], r["status"] + (" (disturbed)" if r.get("disturbed") else ""), bnd + (f" ({nb})" if nb else ""),
                     fmt(r.get("particles"), ","), fmt(r.get("steps"), ","), fmt(r.get("sim_s"), ".3f"), fmt(r.get("wall_s"), ".1f"),
                     fmt(r.get("wall_per_sim_s"), ".1f"), fmt(r.get("particle_steps_per_s"), ",.0f"), fmt(r.get("ms_per_step"), ".1f"),
                     fmt(r.get("mean_dt_ms"), ".3f"), fmt(r.get("iterations_per_step"), ".1f"), fmt(r.get("max_speed"), ".2f"),
                     fmt(r.get("max_density_ratio"), ".3f"), f"{r['process']['foreign_cores']:.2f} (tries {tries})"])
    cases = markdown_table(["case", "status", "boundary", "particles", "steps", "sim s", "stepping wall s", "wall s / sim s", "particle-steps/s",
                            "ms/step", "mean dt ms", "iters/step", "max speed m/s", "max ρ/ρ0", "foreign load (cores)"], rows)
    ratio_rows = [[f"{q['what']}: {q['ours']} / {q['theirs']}", f"{q['wall_per_sim_s_ratio']:.2f}", f"{q['particle_steps_per_s_ratio']:.2f}"]
                  for q in result["ratios"]]
    text = cases + "\n\n" + markdown_table(["ratio (ours / theirs)", "wall s per sim s", "particle-steps per s"], ratio_rows)
    errors = [r["error"] for r in result["cases"].values() if r.get("error")]
    if errors:
        text += "\n\n" + "\n".join(f"* {e}" for e in errors)
    return text + "\n"


def machine_info() -> dict:
    """The hardware record, the peer's version and the turbsph revision."""
    return {**hardware("cpu"), "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "pysplishsplash": package_version("pysplishsplash"), "turbsph_revision": source_version()["commit"],
            "omp_num_threads_splishsplash": 2}


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--cases", default=",".join(DEFAULT_CASES), help=f"comma-separated, run in this order (default {','.join(DEFAULT_CASES)})")
    ap.add_argument("--sim-time", type=float, default=0.5, help="simulated seconds per run (default 0.5)")
    ap.add_argument("--max-wall", type=float, default=400.0, help="wall-time cap of one run's stepping, s (default 400)")
    ap.add_argument("--wall-gap", type=float, default=0.02, help="SPlisHSPlasH's walls moved out by this much per face, m (default 0.02)")
    ap.add_argument("--wcsph-dt", type=float, default=5e-4, help="SPlisHSPlasH WCSPH's fixed time step, s (default 5e-4)")
    ap.add_argument("--threshold", type=float, default=0.3, help="foreign load (cores) that makes a run disturbed (default 0.3)")
    ap.add_argument("--retries", type=int, default=2, help="repeats of a disturbed run (default 2)")
    ap.add_argument("--json", help="write every case's config and results, with the hardware, here")
    ap.add_argument("--markdown", help="write the table and ratios here")
    ap.add_argument("--workdir", help="keep scenes, logs and run folders here (default: a temporary folder, removed)")


def failed_cases(result: dict) -> list[str]:
    """Cases that crashed, and our cases that did not end ok."""
    return [f"{name}: {r['status']}" for name, r in result["cases"].items()
            if r["status"] == "crashed" or (r["tool"] == "turbsph" and r["status"] != "ok")]


def run(args) -> int:
    """``turbsph bench peer``; exit 3 when a case failed."""
    names = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = [c for c in names if c not in SPH_CASES and c not in OUR_CASES]
    if unknown or not names:
        raise bad_input(f"bench peer: unknown case(s) {', '.join(unknown) or '(none)'}; known: {', '.join(list(SPH_CASES) + list(OUR_CASES))}")
    if any(c in SPH_CASES for c in names):
        try:
            unitbox_path()
        except (metadata.PackageNotFoundError, FileNotFoundError) as err:
            raise bad_input(f"bench peer: pysplishsplash is not usable here ({err}); pip install pysplishsplash") from None
    work = Path(args.workdir) if args.workdir else Path(tempfile.mkdtemp(prefix="peer_sph_"))
    work.mkdir(parents=True, exist_ok=True)
    result = {"benchmark": "peer", "machine": machine_info(), "sim_time": args.sim_time, "threshold_cores": args.threshold,
              "scene": {"turbsph": f"sample_scenes/{SCENE_NAME}", "tank": [TANK_LO, TANK_HI], "column": [COLUMN_LO, COLUMN_HI], "spacing": 2 * RADIUS,
                        "rho0": RHO0, "nu": NU, "gravity": -9.81, "splishsplash_wall_gap": args.wall_gap},
              "cases": {}}
    try:
        for name in names:
            log(f"{name} ...")
            result["cases"][name] = run_case(name, args.sim_time, work, args.max_wall, args.threshold, args.retries, log,
                                              wall_gap=args.wall_gap, wcsph_dt=args.wcsph_dt)
            if args.json:
                write_json(args.json, result)
    finally:
        if not args.workdir:
            shutil.rmtree(work, ignore_errors=True)
    result["ratios"] = ratios(result["cases"])
    text = markdown(result)
    print(text)
    if args.json:
        write_json(args.json, result)
    if args.markdown:
        write_text(args.markdown, text)
    failed = failed_cases(result)
    for f in failed:
        log(f"failed: {f}")
    return exit_status(len(failed))


def _child(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m turbsph.pipelines.bench.peer --child SCENE ...``: one SPlisHSPlasH run in its own process (see :func:`run_sph_case`)."""
    ap = argparse.ArgumentParser(prog="python -m turbsph.pipelines.bench.peer")
    ap.add_argument("--child", required=True, help="SPlisHSPlasH scene (JSON)")
    ap.add_argument("--child-result", required=True, help="where to write the run's figures (JSON)")
    ap.add_argument("--child-out", required=True, help="SPlisHSPlasH's output folder")
    ap.add_argument("--sim-time", type=float, required=True, help="simulated seconds")
    ap.add_argument("--max-wall", type=float, required=True, help="wall-time cap, s")
    args = ap.parse_args(argv)
    return child_main(Path(args.child), Path(args.child_result), args.sim_time, args.max_wall, Path(args.child_out))


if __name__ == "__main__":
    sys.exit(_child())
