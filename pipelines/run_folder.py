"""A run folder on disk: its lock, the checks before a new run, ``run.json`` and ``timings.csv``."""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path
from typing import Optional, Sequence

from turbsph.pipelines.cli_common import version
from turbsph.pipelines.errors import CliError

TIMINGS_HEADER = ["frame", "time", "steps", "wall_seconds", "particles", "pressure_iterations"]


def lock_run_folder(path: Path):
    """An exclusive lock on the run folder for this process's lifetime (released by the OS if it dies).

    Two runs (or a run and a --resume) writing into one folder would interleave frames.
    Returns the open lock file; keep it referenced while the run goes on.
    """
    import fcntl

    if path.exists() and not path.is_dir():
        raise CliError(f"output folder {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        handle = open(path / ".turbsph.lock", "a")  # append: an existing lock file is not touched
    except OSError as err:
        raise CliError(f"output folder {path} is not writable: {err.strerror or err}") from None
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        raise CliError(f"output folder {path} is in use by another turbsph run; wait for it or choose another --out") from None
    return handle


def prepare_out_dir(path: Path, series_name: str, overwrite: bool) -> None:
    """Make sure ``path`` can take a new run of ``series_name``: writable, and holding no run unless ``overwrite``."""
    try:
        if path.exists() and not path.is_dir():
            raise CliError(f"output folder {path} exists and is not a folder")
    except OSError as err:
        raise CliError(f"output folder {path} cannot be used: {err.strerror or err}") from None
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".turbsph_write_probe"
        probe.write_bytes(b"ok")
        probe.unlink()
    except OSError as err:
        raise CliError(f"output folder {path} is not writable: {err.strerror or err}") from None
    existing = path / f"{series_name}.pvd"
    try:
        if existing.exists() and not overwrite:
            resume = f", 'turbsph run --resume {path}' to continue it" if (path / "checkpoint.npz").is_file() else ""
            raise CliError(f"output folder {path} already holds a series ({existing.name}); pass --overwrite to replace it{resume} or choose another --out")
        other = _other_scene_in(path, series_name)
        if other is not None and not overwrite:
            raise CliError(f"output folder {path} holds a run of another scene ({other!r}); pass --overwrite to replace it or choose another --out")
        if overwrite:
            for old in path.glob(f"{series_name}_*.vtu"):
                old.unlink()
            stale = path / "checkpoint.npz"  # the replaced run's: --resume must not continue it
            if stale.is_file():
                stale.unlink()
    except OSError as err:
        raise CliError(f"cannot use {existing} in output folder {path}: {err.strerror or err}") from None


def _other_scene_in(path: Path, series_name: str) -> Optional[str]:
    """The name of another scene whose run is in ``path`` (from its run.json, else its series index), else None."""
    record = path / "run.json"
    if record.is_file():
        scene = read_json(record).get("scene")
        name = scene.get("name") if isinstance(scene, dict) else None
        if name and name != series_name:
            return str(name)
        if name == series_name:
            return None
    ours = {series_name, f"{series_name}_kernels", f"{series_name}_surface"}
    others = sorted(p.stem for p in path.glob("*.pvd") if p.stem not in ours and not p.stem.endswith(("_kernels", "_surface")))
    return others[0] if others else None


def read_json(path: Path) -> dict:
    """A JSON object from ``path``; {} where it is missing or unreadable."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


class RunRecord:
    """``RUN_DIR/run.json``: the scene as run, device, step loop, particle counts and how far the run got.

    Written (atomically) when the run starts, after every frame (``status`` "running") and when it
    ends ("done", "unstable", "stopped" with ``stopped_by``, or "failed"), with its ``exit_code``.
    """

    def __init__(self, out: Path, scene, sim, resumed_after: Optional[int] = None):
        self.out = out
        self.scene = scene
        self.sim = sim
        self.resumed_after = resumed_after
        self.started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        previous = read_json(out / "run.json") if resumed_after is not None else {}
        self.domain_walls: Optional[str] = previous.get("domain_walls")  # written once, by the run that started
        self.obstacle_files: list = list(previous.get("obstacle_files", []))
        self.surface_series: Optional[str] = previous.get("surface_series")
        self.checkpoint_frame: Optional[int] = resumed_after  # the frame the newest checkpoint follows
        self._scene_dict = None

    def write(self, status: str, code: Optional[int], last_good: int, **extra) -> None:
        """Replace run.json; an unwritable folder is not an error here (the frames report it)."""
        from turbsph.solver.scene import scene_to_dict

        if self._scene_dict is None:
            self._scene_dict = scene_to_dict(self.scene)
        sim = self.sim
        record = {
            "turbsph": version(),
            "status": status,
            "scene": self._scene_dict,
            "device": str(sim.device),
            "step_loop": "graph" if sim.use_graph else f"host ({sim.graph_reason})" if getattr(sim, "graph_reason", None) else "host",
            "fluid_particles": sim.particle_count,
            "boundary_particles": int(sim.boundary_count),
            "frames": self.scene.output.frames,
            "frames_done": max(last_good, 0),  # the last frame written (0: only the initial state)
            "frames_written": last_good + 1,
            "checkpoint_frame": self.checkpoint_frame,
            "started": self.started,
            "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "exit_code": code,
            "wall_net_particle_steps": sim.health.wall_net_total,  # what the drift's wall net stopped (solver/advection.py)
        }
        record["obstacle_files"] = self.obstacle_files
        if self.surface_series:
            record["surface_series"] = self.surface_series
        if self.domain_walls:
            record["domain_walls"] = self.domain_walls
        if self.resumed_after is not None:
            record["resumed_after_frame"] = self.resumed_after
        record.update(extra)
        try:
            tmp = self.out / ".run.json.tmp"
            tmp.write_text(json.dumps(record, indent=2))
            os.replace(tmp, self.out / "run.json")
        except OSError:
            pass


def drop_frames_after(folder: Path, series_names: Sequence[str], last: int, timings_path: Path) -> None:
    """Remove what a stopped run wrote after frame ``last``: frame files, temporary files, timing rows."""
    from turbsph.vtk_io.series import frame_index_from_name

    for entry in folder.iterdir():
        name = entry.name
        stale = name.startswith(".") and name.endswith(".tmp")  # left by a killed writer
        stale = stale or any((frame_index_from_name(s, name) or -1) > last for s in series_names)
        if stale and entry.is_file():
            entry.unlink()
    rows = []
    if timings_path.is_file():
        with open(timings_path, newline="") as fh:
            rows = [r for r in csv.reader(fh)][1:]
    keep = [r for r in rows if len(r) == len(TIMINGS_HEADER) and r[0].isdigit() and int(r[0]) <= last]
    tmp = timings_path.with_name(f".{timings_path.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        table = csv.writer(fh)
        table.writerow(TIMINGS_HEADER)
        table.writerows(keep)
    os.replace(tmp, timings_path)
