"""What every benchmark shares: the hardware record, JSON files, tables, scene scaling, exit codes, quiet Warp.

Every ``turbsph bench`` subcommand records :func:`hardware` and :func:`source_version` in its JSON,
writes that JSON with :func:`write_json` (or :func:`append_jsonl`), prints its results with
:func:`markdown_table`, and ends with :func:`exit_status` (non-zero when a case failed). Bad input is a
:class:`turbsph.pipelines.errors.CliError` (the CLI prints its one line and exits 2).
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Iterable, Optional, Sequence

from turbsph.pipelines.errors import EXIT_BAD_INPUT, EXIT_OK, CliError

#: at least one case failed (unstable, out of memory, an error); it is in the table and the JSON with its reason.
#: The value of ``turbsph run``'s "the simulation went unstable".
EXIT_CASE_FAILED = 3

#: the repository (or site-packages after ``pip install``): ``sample_scenes/`` is installed beside ``pipelines/``
_ROOT = Path(__file__).resolve().parents[2]


def bad_input(message: str) -> CliError:
    """The error of a bad option or file: one line, exit status 2."""
    return CliError(message, EXIT_BAD_INPUT)


def exit_status(failed: int) -> int:
    """0 when no case failed, :data:`EXIT_CASE_FAILED` otherwise."""
    return EXIT_CASE_FAILED if failed else EXIT_OK


def log(line: str) -> None:
    """Progress on stderr (stdout carries the tables)."""
    print(line, file=sys.stderr, flush=True)


# ------------------------------------------------------------------ scenes


def scenes_dir() -> Path:
    """``sample_scenes/``: the repository's copy, or the one installed with turbsph."""
    folder = _ROOT / "sample_scenes"  # the repository's folder, or site-packages/sample_scenes (package data)
    if (folder / "dam_break.toml").is_file():
        return folder
    raise bad_input(f"the sample scenes are not installed (looked in {_ROOT / 'sample_scenes'}); reinstall turbsph")


def sample_scene(name: str) -> Path:
    """The path of ``sample_scenes/NAME`` (e.g. 'dam_break.toml') wherever turbsph is installed."""
    return scenes_dir() / name


def scene_argument(text: str) -> str:
    """A ``--scene`` value: the file as given if it exists, else the sample scene of that name (``dam_break.toml``)."""
    path = Path(text)
    if path.is_file():
        return str(path)
    if path.parent in (Path("."), Path("sample_scenes")):
        installed = scenes_dir() / path.name
        if installed.is_file():
            return str(installed)
    raise bad_input(f"scene file not found: {text}")


def check_scene(path, overrides: Sequence[str] = ()):
    """The scene ``path`` with ``overrides`` loaded once up front: a bad file or ``--set`` is bad input (one line, exit 2)."""
    from turbsph.solver.scene import SceneError, load_scene

    try:
        return load_scene(path, list(overrides))
    except SceneError as err:
        raise bad_input(f"{path}: {err}") from None


def parse_count(text: str) -> int:
    """'24k' -> 24000, '1M' -> 1000000, '250000' -> 250000."""
    t = text.strip().lower().replace("_", "")
    scale = {"k": 1_000, "m": 1_000_000}.get(t[-1:], 1)
    try:
        value = float(t[:-1] if scale > 1 else t) * scale
    except ValueError:
        raise bad_input(f"--sizes: {text!r} is not a particle count (e.g. 24k, 1M)") from None
    if not value >= 1:
        raise bad_input(f"--sizes: {text!r} must be at least 1 particle")
    return int(round(value))


def parse_sizes(text: str) -> list[int]:
    """A ``--sizes`` list: '24k,250k,1M' -> [24000, 250000, 1000000] (a bad entry is a one-line error)."""
    sizes = [parse_count(t) for t in text.split(",") if t.strip()]
    if not sizes:
        raise bad_input("--sizes: no particle count given")
    return sizes


def parse_choices(option: str, text: str, allowed: Sequence[str]) -> list[str]:
    """A comma-separated option whose entries must be among ``allowed``."""
    values = [v.strip() for v in text.split(",") if v.strip()]
    bad = [v for v in values if v not in allowed]
    if bad or not values:
        raise bad_input(f"{option} {bad[0] if bad else text!r}: use {', '.join(allowed)}")
    return values


def parse_floats(option: str, text: str) -> list[float]:
    """A comma-separated list of numbers ('' is the empty list)."""
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise bad_input(f"{option} {text!r}: expected comma-separated numbers") from None


def fluid_lattice_count(scene) -> int:
    """Particles the scene's fluid blocks hold on its lattice (before overlap removal)."""
    from turbsph.solver.geometry import box_lattice_shape

    return sum(math.prod(box_lattice_shape(b.lo, b.hi, scene.particles.spacing)) for b in scene.fluid_blocks)


def spacing_for_count(scene_path, target: int, overrides: Sequence[str] = ()) -> tuple[float, int]:
    """The particle spacing whose fluid lattice is closest to ``target`` particles, and that count."""
    from turbsph.solver.scene import load_scene

    base = load_scene(scene_path, list(overrides))
    n0 = fluid_lattice_count(base)
    if n0 == 0:
        raise bad_input(f"{scene_path}: no fluid blocks to scale")
    spacing = base.particles.spacing * (n0 / target) ** (1.0 / 3.0)
    best = None
    for trial in (spacing * f for f in (0.995, 1.0, 1.005)):
        n = fluid_lattice_count(load_scene(scene_path, [*overrides, f"particles.spacing={trial:.8g}"]))
        if best is None or abs(n - target) < abs(best[1] - target):
            best = (float(f"{trial:.8g}"), n)
    return best


# ------------------------------------------------------------------ Warp and the device


def init_warp():
    """Warp, initialised as ``turbsph run`` does it: no banner, no "Module ... load" lines, no driver noise."""
    from turbsph.pipelines.warp_setup import init_warp as cli_init_warp  # the CLI's one initialisation

    return cli_init_warp()


def resolve_device(requested: Optional[str]) -> str:
    """``requested`` ('cpu', 'cuda', 'cuda:1'), or cuda when present; a one-line error for a CUDA device that is not there."""
    wp = init_warp()
    if requested is None:
        return "cuda" if wp.is_cuda_available() else "cpu"
    if requested.startswith("cuda") and not wp.is_cuda_available():
        raise bad_input(f"--device {requested}: no CUDA device is available here (use --device cpu)")
    if requested != "cpu" and not requested.startswith("cuda"):
        raise bad_input(f"--device {requested!r}: use cpu or cuda")
    return requested


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def package_version(dist: str) -> Optional[str]:
    """The installed version of a distribution, or None."""
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def hardware(device: Optional[str] = None, description: Optional[str] = None) -> dict:
    """What a benchmark ran on: CPU, cores, OS, versions, and the GPU's name and memory on a CUDA device."""
    wp = init_warp()
    record = {
        "description": description or platform.node(),
        "host": platform.node(),
        "cpu": _cpu_model(),
        "logical_cpus": os.cpu_count(),
        "platform": platform.platform(terse=True),
        "python": platform.python_version(),
        "warp": wp.config.version,
        "numpy": package_version("numpy"),
        "turbsph": package_version("turbsph"),
        "device": device,
    }
    if device and device.startswith("cuda"):
        dev = wp.get_device(device)
        record.update(device_name=dev.name, device_memory_bytes=int(dev.total_memory), threads="CUDA")
    else:
        record.update(device_name=record["cpu"], threads="Warp CPU backend: each kernel launch runs on one thread")
    return record


def hardware_line(hw: dict) -> str:
    """One sentence naming the hardware of a :func:`hardware` record."""
    where = hw.get("device_name") or hw.get("cpu")
    gib = f", {hw['device_memory_bytes'] / 2**30:.0f} GiB" if hw.get("device_memory_bytes") else ""
    return (f"{where}{gib} (`{hw.get('device')}`); host CPU {hw.get('cpu')}, {hw.get('logical_cpus')} logical CPUs, "
            f"{hw.get('platform')}, Python {hw.get('python')}, Warp {hw.get('warp')}")


def source_version() -> dict:
    """The commit the benchmark ran (None outside a git checkout) and whether solver/ had uncommitted changes."""

    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=_ROOT, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "HEAD") if (_ROOT / ".git").exists() else ""
    dirty = bool(commit and git("status", "--porcelain", "--", "solver"))
    return {"commit": commit or None, "short": (commit[:7] + ("+dirty" if dirty else "")) if commit else None, "solver_dirty": dirty}


# ------------------------------------------------------------------ files


def write_json(path, data) -> Path:
    """Write ``data`` as JSON to ``path`` atomically (a temporary file, then a rename); the folder is made."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path


def append_jsonl(path, record: dict) -> Path:
    """Append one JSON line to ``path`` (a record per run, for series of separate commands)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(record, default=str) + "\n")
    return path


def write_text(path, text: str) -> Path:
    """Write a Markdown (or other text) file; the folder is made."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text if text.endswith("\n") else text + "\n", encoding="utf-8")
    return path


# ------------------------------------------------------------------ tables


def fmt(value, spec: str = ".4g", missing: str = "-") -> str:
    """``value`` formatted with ``spec``; ``missing`` for None or a non-finite float.

    Specs beyond Python's: 'pct' (0.123 -> '12.3 %'), 'spct' (signed percent).
    """
    if value is None or value == "" or (isinstance(value, float) and not math.isfinite(value)):
        return missing
    if spec == "pct":
        return f"{100 * value:.1f} %"
    if spec == "spct":
        return f"{100 * value:+.1f} %"
    return format(value, spec)


def markdown_table(header: Sequence[str], rows: Iterable[Sequence], align: Optional[str] = None) -> str:
    """A Markdown table (it reads in a terminal too). ``align``: one letter per column, l (default) / r / c."""
    align = (align or "l" * len(header)).ljust(len(header), "l")
    rule = {"l": "---", "r": "---:", "c": ":---:"}
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(rule[a] for a in align) + "|"]
    for row in rows:
        lines.append("| " + " | ".join(str(c) for c in row) + " |")
    return "\n".join(lines)


# ------------------------------------------------------------------ frames


def fluid_energies(frame, *, mass: float, gravity, datum) -> tuple[float, float]:
    """(kinetic, gravitational potential) energy of a frame's fluid [J]: 1/2 m sum |u|^2 and -m sum (x - datum) . g."""
    import numpy as np

    u = frame.point_data["velocity"].astype(np.float64)
    x = frame.positions.astype(np.float64)
    return 0.5 * mass * float((u * u).sum()), -mass * float(((x - np.asarray(datum, dtype=np.float64)) @ np.asarray(gravity, dtype=np.float64)).sum())
