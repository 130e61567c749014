"""CPU cores used by a step: the dam break with range launches (solver/passes.py) on 1 thread against N threads.

    python lab/cpu_threads.py [--threads 1,2] [--rounds 2] [--steps 20] [--warmup 10] [--profile-steps 5]
                              [--variants method,conventional] [--scene sample_scenes/dam_break.toml]
                              [--json docs/benchmarks/cpu/cpu_threads.json]

For each variant (``method``: the scene as it is; ``conventional``: solver.scene.CONVENTIONAL_OVERRIDES) one
Simulation per thread count is built (TURBSPH_CPU_THREADS set before each, so every Launcher of it, the
neighbour searches' included, gets that count), all are warmed up, then timed in alternation: each round
times ``--steps`` free-running steps of every thread count in turn (the order flips every round), so the
runs see the same flow phase and the same machine drift. Each batch records the wall time, the cores this
process used (process CPU time / wall) and the cores other processes used meanwhile (/proc/stat busy time
minus ours: this VM is shared and noisy). At the end the sims have taken the same steps, and their
positions must be bitwise equal (checked).

Then, per thread count, ``--profile-steps`` steps with every launch timed (host wall time per kernel: a
CPU launch is synchronous) and classified: ``threaded`` (a range-safe kernel, split now), ``serial``
(no range twin: atomics, scatters, prefix sums, tiny launches) and ``serial, range-safe candidate`` (a
per-particle kernel in a file still to be converted, no atomics in its source). The estimate after
conversion applies the measured speed-up of the threaded kernels to the candidates (an estimate, not a
measurement). And the per-pass profile (Simulation(profile=True): a sync after each pass).
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path

import numpy as np
import warp as wp

ROOT = Path(__file__).resolve().parents[1]
CANDIDATE_MODULES = ("forces", "density", "pressure", "boundary", "walls", "initial_state", "simulation", "scene")


def proc_busy_seconds() -> float:
    """Busy CPU seconds of the whole machine so far (/proc/stat: all but idle and iowait)."""
    with open("/proc/stat") as f:
        fields = [int(v) for v in f.readline().split()[1:]]
    return (sum(fields) - fields[3] - fields[4]) / os.sysconf("SC_CLK_TCK")


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def git_commit() -> str | None:
    """HEAD of the tree this script runs from, and whether files differ from it (None outside a git checkout)."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + (" (with uncommitted changes)" if dirty else "")


def build(scene_path: Path, overrides, threads: int):
    from turbsph.solver.passes import THREADS_ENV
    from turbsph.solver.scene import load_scene
    from turbsph.solver.simulation import Simulation

    os.environ[THREADS_ENV] = str(threads)
    sim = Simulation(load_scene(scene_path, list(overrides)), device="cpu")
    assert sim.launch.threads == threads and sim.fluid_nb.launch.threads == threads
    sim.begin_free_run()
    return sim


def wait_quiet(max_foreign: float, max_wait: float) -> float:
    """Wait (up to max_wait s) until other processes use at most max_foreign cores over 1 s; returns the last reading."""
    t_end = time.perf_counter() + max_wait
    while True:
        busy0, own0, t0 = proc_busy_seconds(), time.process_time(), time.perf_counter()
        time.sleep(1.0)
        wall = time.perf_counter() - t0
        foreign = max(proc_busy_seconds() - busy0 - (time.process_time() - own0), 0.0) / wall
        if foreign <= max_foreign or time.perf_counter() > t_end:
            return foreign


def timed_batch(sim, steps: int) -> dict:
    busy0, own0, t0 = proc_busy_seconds(), time.process_time(), time.perf_counter()
    sim.run_steps(steps)
    wall = time.perf_counter() - t0
    own = time.process_time() - own0
    busy = proc_busy_seconds() - busy0
    return {"ms_per_step": 1e3 * wall / steps, "cores_used": own / wall, "foreign_cores": max(busy - own, 0.0) / wall}


class LaunchProfile:
    """Host wall time per kernel over the profiled steps: Launcher.ranges calls as one entry each, direct
    wp.launch calls from the main thread (range launches from pool threads are inside a ranges entry)."""

    def __init__(self):
        from turbsph.solver import passes

        self.passes = passes
        self.seconds = collections.defaultdict(float)
        self.calls = collections.Counter()
        self.kernels = {}
        self.dims = collections.defaultdict(int)
        self.split = collections.defaultdict(int)  # the most ranges a Launcher cut the kernel's launches into
        self._depth = threading.local()

    def __enter__(self):
        passes, prof = self.passes, self
        self._launch, self._ranges = wp.launch, passes.Launcher.ranges

        def launch(kernel, *args, **kw):
            if threading.current_thread() is not threading.main_thread() or getattr(prof._depth, "n", 0):
                return prof._launch(kernel, *args, **kw)
            t = time.perf_counter()
            out = prof._launch(kernel, *args, **kw)
            prof._record(kernel, time.perf_counter() - t, kw.get("dim", args[0] if args else 0))
            return out

        def ranges(self_, kernel, dim, inputs_of, block_dim=None):
            prof._depth.n = getattr(prof._depth, "n", 0) + 1
            t = time.perf_counter()
            try:
                n = prof._ranges(self_, kernel, dim, inputs_of, block_dim)
                prof.split[kernel.key] = max(prof.split[kernel.key], n)
                return n
            finally:
                prof._depth.n -= 1
                prof._record(kernel, time.perf_counter() - t, dim)

        wp.launch = launch
        passes.Launcher.ranges = ranges
        return self

    def __exit__(self, *exc):
        wp.launch = self._launch
        self.passes.Launcher.ranges = self._ranges

    def _record(self, kernel, seconds, dim):
        key = kernel.key
        self.seconds[key] += seconds
        self.calls[key] += 1
        self.kernels[key] = kernel
        self.dims[key] = max(self.dims[key], int(dim) if isinstance(dim, int) else 0)

    def kind(self, key: str) -> str:
        """threaded (split into ranges), whole (range-safe, but too short to split: Launcher.min_split_seconds;
        on 1 thread every range-safe kernel counts as threaded), serial, or serial, range-safe candidate."""
        kernel = self.kernels[key]
        fewest = getattr(kernel, self.passes._MIN_PER_RANGE, self.passes.MIN_PER_RANGE)  # range_safe(min_per_range=)
        if self.passes.range_twin(kernel) is not None and self.dims[key] >= 2 * fewest:
            one_thread = os.environ.get(self.passes.THREADS_ENV) == "1"
            return "threaded" if one_thread or self.split[key] > 1 else "whole (range-safe, < 1 ms)"
        module = kernel.func.__module__.rsplit(".", 1)[-1]
        path = kernel.func.__module__
        theirs = any(f".{m}" in f".{path}" for m in CANDIDATE_MODULES)
        if theirs and "atomic_" not in kernel.adj.source and self.dims[key] >= 2 * self.passes.MIN_PER_RANGE:
            return "serial, range-safe candidate"
        return "serial" + (f" ({module})" if theirs else "")


def profile(sim, steps: int) -> tuple[dict, dict]:
    os.environ["TURBSPH_CPU_THREADS"] = str(sim.launch.threads)  # LaunchProfile.kind reads it
    with LaunchProfile() as prof:
        sim.run_steps(steps)
    kernels = {k: {"ms_per_step": 1e3 * v / steps, "calls_per_step": prof.calls[k] / steps, "kind": prof.kind(k)}
               for k, v in sorted(prof.seconds.items(), key=lambda kv: -kv[1])}
    sim.profile = True
    sim.reset_stats()
    sim.run_steps(steps)
    stats = sim.reset_stats()
    sim.profile = False
    passes = {k: 1e3 * v / steps for k, v in sorted(stats.pass_seconds.items(), key=lambda kv: -kv[1])}
    return kernels, passes


def estimate(kernels_1: dict, kernels_n: dict) -> dict:
    """Fractions of the 1-thread step (summed launch times; kinds as the N-thread run split them) and the
    speed-up after conversion (an estimate)."""
    total = sum(k["ms_per_step"] for k in kernels_1.values())
    kind = {name: kernels_n.get(name, k)["kind"] for name, k in kernels_1.items()}
    by_kind = collections.defaultdict(float)
    for name, k in kernels_1.items():
        by_kind[kind[name]] += k["ms_per_step"]
    threaded_1 = by_kind["threaded"]
    threaded_n = sum(kernels_n[name]["ms_per_step"] for name in kernels_1 if kind[name] == "threaded" and name in kernels_n)
    s = threaded_1 / threaded_n if threaded_n > 0 else 1.0
    cand = by_kind["serial, range-safe candidate"]
    serial_rest = total - threaded_1 - cand
    now = total / (serial_rest + cand + threaded_1 / s) if total else 1.0
    after = total / (serial_rest + (cand + threaded_1) / s) if total else 1.0
    return {"launch_ms_per_step_1_thread": total, "fraction_threaded_now": threaded_1 / total if total else 0.0,
            "fraction_candidates": cand / total if total else 0.0, "fraction_serial_rest": serial_rest / total if total else 0.0,
            "threaded_kernels_speedup": s, "speedup_from_launch_times_now": now, "estimated_speedup_after_conversion": after,
            "ms_by_kind_1_thread": dict(by_kind)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", type=Path, default=ROOT / "sample_scenes" / "dam_break.toml")
    ap.add_argument("--variants", default="method,conventional")
    ap.add_argument("--threads", default="1,2", help="thread counts to alternate (default 1,2)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=20, help="steps per timed batch")
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--profile-steps", type=int, default=5)
    ap.add_argument("--max-foreign", type=float, default=0.3, help="wait before a batch until other processes use at most this many cores")
    ap.add_argument("--max-wait", type=float, default=60.0, help="... for at most this many seconds (then time anyway; the load is recorded)")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    wp.config.quiet = True
    wp.init()
    from turbsph.solver.passes import cpu_count
    from turbsph.solver.scene import CONVENTIONAL_OVERRIDES

    counts = [int(t) for t in a.threads.split(",")]
    variants = {"method": (), "conventional": tuple(CONVENTIONAL_OVERRIDES)}
    out = {"command": "python lab/cpu_threads.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "machine": {"cpu": cpu_model(), "cores": cpu_count(), "python": platform.python_version(), "warp": wp.__version__},
           "date": time.strftime("%Y-%m-%d %H:%M"), "commit": git_commit(), "variants": {}}
    for name in a.variants.split(","):
        sims = {t: build(a.scene, variants[name], t) for t in counts}
        for sim in sims.values():
            sim.run_steps(a.warmup)
        rows = []
        for r in range(a.rounds):
            for t in counts if r % 2 == 0 else counts[::-1]:
                before = wait_quiet(a.max_foreign, a.max_wait)
                row = {"round": r, "threads": t, "foreign_cores_before": before, **timed_batch(sims[t], a.steps)}
                rows.append(row)
                print(f"{name:12s} round {r} threads {t}: {row['ms_per_step']:7.1f} ms/step, {row['cores_used']:.2f} cores, "
                      f"others {row['foreign_cores']:.2f} cores", flush=True)
        x = {t: s.state.x.numpy()[: s.particle_count] for t, s in sims.items()}
        same = all(np.array_equal(x[counts[0]], x[t]) for t in counts)
        prof = {t: profile(sims[t], a.profile_steps) for t in counts}
        median = {t: float(np.median([row["ms_per_step"] for row in rows if row["threads"] == t])) for t in counts}
        ratios = [rows[i]["ms_per_step"] / rows[i + 1]["ms_per_step"] if rows[i]["threads"] == counts[0] else
                  rows[i + 1]["ms_per_step"] / rows[i]["ms_per_step"] for i in range(0, len(rows) - 1, len(counts))] if len(counts) == 2 else []
        est = estimate(prof[counts[0]][0], prof[counts[-1]][0])
        out["variants"][name] = {"particles": sims[counts[0]].particle_count, "steps_taken": sims[counts[0]].step_count,
                                 "positions_bitwise_equal": same, "batches": rows, "median_ms_per_step": median,
                                 "speedup_per_round": ratios, "kernels": {t: prof[t][0] for t in counts},
                                 "passes": {t: prof[t][1] for t in counts}, "estimate": est}
        print(f"\n{name}: {sims[counts[0]].particle_count} particles, positions bitwise equal across thread counts: {same}")
        print("median ms/step: " + ", ".join(f"{t} thr {median[t]:.1f}" for t in counts)
              + (f"; speed-up per round {', '.join(f'{q:.2f}x' for q in ratios)}" if ratios else ""))
        print(f"\n{'kernel':42s} {'kind':32s} " + " ".join(f"{str(t) + ' thr ms':>10s}" for t in counts) + "   speed-up")
        k1, kn = prof[counts[0]][0], prof[counts[-1]][0]
        for key in k1:
            k = kn.get(key, k1[key])
            vals = [prof[t][0].get(key, {}).get("ms_per_step", 0.0) for t in counts]
            sp = vals[0] / vals[-1] if vals[-1] else 0.0
            print(f"{key[:42]:42s} {k['kind'][:32]:32s} " + " ".join(f"{v:10.2f}" for v in vals) + f"   {sp:6.2f}x")
        print(f"\n{'pass':52s} " + " ".join(f"{str(t) + ' thr ms':>10s}" for t in counts))
        for key in prof[counts[0]][1]:
            print(f"{key[:52]:52s} " + " ".join(f"{prof[t][1].get(key, 0.0):10.2f}" for t in counts))
        print(f"\nthreaded now: {100 * est['fraction_threaded_now']:.0f} % of the 1-thread launch time (kernels {est['threaded_kernels_speedup']:.2f}x); "
              f"candidates in files still to convert: {100 * est['fraction_candidates']:.0f} %; serial rest {100 * est['fraction_serial_rest']:.0f} %; "
              f"estimated step speed-up after conversion: {est['estimated_speedup_after_conversion']:.2f}x\n", flush=True)
        del sims
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
