"""Table 1 of the paper (time per frame, conventional SPH vs. the method) from the runs' own timing records.

Each run folder holds ``timings.csv`` (frame, time, steps, wall_seconds,
particles, pressure_iterations; one row per simulated frame) and ``run.json``.
Time per frame is the paper's definition: the summed simulation wall time
divided by the number of frames (output writing is not in ``wall_seconds``).
The particle count is the one at the last frame (for an emitting scene, the
particles in the domain then, as the paper's "emitted particles at the last
frame").

The row and table functions (:func:`table1_row`, :func:`table1_markdown`) import no VTK, so that
``turbsph bench frames`` can print a Table 1 row where only Warp and numpy are installed; reading run
folders goes through :mod:`turbsph.pipelines.analysis` (VTK), imported when a run folder is read.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

PAPER_DEVICE = "NVIDIA GTX 580"
PAPER_TABLE1 = {
    # scene name in turbsph -> the paper's row: (scene, particles, SPH s/frame, ours s/frame, difference s)
    "dam_break": ("Dam", 24_000, 1.13, 1.58, 0.45),
    "stream": ("Stream", 45_000, 1.023, 1.26, 0.237),
}

COLUMNS = (
    "scene", "particles", "sph_particles", "method_particles", "device", "frames", "sph_seconds_per_frame", "method_seconds_per_frame",
    "difference_seconds", "ratio", "paper_scene", "paper_particles", "paper_sph_seconds_per_frame",
    "paper_method_seconds_per_frame", "paper_difference_seconds", "paper_device",
)


def read_timings(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """The columns of a run's ``timings.csv`` as arrays (float; ``frame``, ``steps``, ``particles`` int).

    Raises
    ------
    PipelineError
        If the file is missing, has no rows or lacks a column.
    """
    from .analysis import PipelineError

    path = Path(run_dir) / "timings.csv"
    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
    except FileNotFoundError:
        raise PipelineError(f"{run_dir}: no timings.csv (is this a folder written by 'turbsph run'?)") from None
    except OSError as err:
        raise PipelineError(f"{path}: cannot read ({err.strerror or err})") from None
    needed = ("frame", "wall_seconds", "particles", "steps")
    if not rows or any(name not in rows[0] for name in needed):
        raise PipelineError(f"{path}: expected rows with columns {', '.join(needed)}")
    integer = {"frame", "steps", "particles", "pressure_iterations"}
    try:
        return {name: np.asarray([row[name] for row in rows], dtype=np.int64 if name in integer else np.float64)
                for name in rows[0]}
    except ValueError as err:
        raise PipelineError(f"{path}: a value is not a number ({err})") from None


def timing_summary(run_dir: str | os.PathLike) -> dict:
    """Scene, method or not, device, frames, particles (last frame) and seconds per frame of one run."""
    from .analysis import is_method_run, run_record

    record = run_record(run_dir)
    timings = read_timings(run_dir)
    frames = len(timings["frame"])
    return {
        "run": str(run_dir),
        "scene": record.get("scene", {}).get("name", Path(run_dir).name),
        "method": is_method_run(record),
        "device": str(record.get("device", "?")),
        "frames": frames,
        "particles": int(timings["particles"][-1]),
        "seconds_per_frame": float(timings["wall_seconds"].sum()) / frames,
        "steps_per_frame": float(timings["steps"].sum()) / frames,
    }


def table1_rows(run_dirs: Sequence[str | os.PathLike]) -> list[dict]:
    """One row per scene from pairs of runs (each scene once conventional, once with the method), any order.

    Raises
    ------
    PipelineError
        If a scene does not have exactly one conventional and one method run.
    """
    from .analysis import PipelineError

    if not run_dirs:
        raise PipelineError("table1 needs run folders: a conventional run and a method run of each scene")
    groups: dict[str, list[dict]] = {}
    for run_dir in run_dirs:
        summary = timing_summary(run_dir)
        groups.setdefault(summary["scene"], []).append(summary)
    rows = []
    for scene, runs in groups.items():
        sph = [r for r in runs if not r["method"]]
        ours = [r for r in runs if r["method"]]
        if len(sph) != 1 or len(ours) != 1:
            raise PipelineError(
                f"scene {scene!r}: table1 needs one conventional and one method run, got {len(sph)} conventional "
                f"({', '.join(r['run'] for r in sph) or '-'}) and {len(ours)} method ({', '.join(r['run'] for r in ours) or '-'})"
            )
        rows.append(table1_row(sph[0], ours[0]))
    return rows


def table1_row(sph: Mapping, ours: Mapping) -> dict:
    """The Table 1 row of a conventional and a method run of one scene, with the paper's numbers where it has the scene."""
    paper = PAPER_TABLE1.get(sph["scene"])
    devices = sph["device"] if sph["device"] == ours["device"] else f"{sph['device']} / {ours['device']}"
    return {
        "scene": sph["scene"],
        "particles": ours["particles"],  # the method run's, at its last frame
        "sph_particles": sph["particles"],
        "method_particles": ours["particles"],
        "device": devices,
        "frames": ours["frames"] if ours["frames"] == sph["frames"] else f"{sph['frames']} / {ours['frames']}",
        "sph_seconds_per_frame": sph["seconds_per_frame"],
        "method_seconds_per_frame": ours["seconds_per_frame"],
        "difference_seconds": ours["seconds_per_frame"] - sph["seconds_per_frame"],
        "ratio": ours["seconds_per_frame"] / sph["seconds_per_frame"] if sph["seconds_per_frame"] > 0 else float("nan"),
        "paper_scene": paper[0] if paper else "",
        "paper_particles": paper[1] if paper else "",
        "paper_sph_seconds_per_frame": paper[2] if paper else "",
        "paper_method_seconds_per_frame": paper[3] if paper else "",
        "paper_difference_seconds": paper[4] if paper else "",
        "paper_device": PAPER_DEVICE if paper else "",
    }


def _seconds(value, spec: str = ".3g") -> str:
    return "-" if value == "" else f"{float(value):{spec}} s"


def _signed(value, spec: str = "+.3g") -> str:
    return "-" if value == "" else f"{float(value):{spec}} s"


def _count(value) -> str:
    return "-" if value == "" else (f"{value:,}" if isinstance(value, (int, np.integer)) else str(value))


def table1_markdown(rows: Sequence[Mapping]) -> str:
    """Table 1 as Markdown: our numbers, then the paper's (GTX 580) beside them."""
    lines = [
        "| scene | particles | device | SPH method | our method | difference | ratio | paper: particles | paper: SPH | paper: ours | paper: difference |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        paper_ratio = "" if row["paper_scene"] == "" else f" ({row['paper_method_seconds_per_frame'] / row['paper_sph_seconds_per_frame']:.2f}x)"
        particles = _count(row["method_particles"])
        if row["sph_particles"] != row["method_particles"]:
            particles = f"{_count(row['sph_particles'])} / {particles}"
        lines.append(
            f"| {row['scene']} | {particles} | {row['device']} | {_seconds(row['sph_seconds_per_frame'])} | "
            f"{_seconds(row['method_seconds_per_frame'])} | {_signed(row['difference_seconds'])} | {float(row['ratio']):.2f}x | "
            f"{_count(row['paper_particles'])} | {_seconds(row['paper_sph_seconds_per_frame'], 'g')} | "
            f"{_seconds(row['paper_method_seconds_per_frame'], 'g')} | {_signed(row['paper_difference_seconds'], '+g')}{paper_ratio} |"
        )
    lines += [
        "",
        "Time per frame = summed simulation wall time / frames (the paper's definition; writing output is not included). "
        f"Paper: Table 1, {PAPER_DEVICE}, Intel CPU, 8 GB RAM. Particles: at the last frame (conventional / method where they differ).",
    ]
    return "\n".join(lines) + "\n"


def write_table1(rows: Sequence[Mapping], markdown_path: str | os.PathLike, *, csv_path: str | os.PathLike | None = None) -> list[Path]:
    """Write the Markdown table and its CSV (default: the Markdown path with ``.csv``); return both paths."""
    markdown_path = Path(markdown_path)
    csv_path = Path(csv_path) if csv_path is not None else markdown_path.with_suffix(".csv")
    markdown_path.write_text(table1_markdown(rows))
    with open(csv_path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(COLUMNS))
        writer.writeheader()
        for row in rows:
            writer.writerow({key: (f"{row[key]:.6g}" if isinstance(row[key], float) else row[key]) for key in COLUMNS})
    return [markdown_path, csv_path]
