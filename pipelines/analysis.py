"""Numbers from a run folder: run records, frame lookup, energy, enstrophy, vorticity histograms.

Every function here reads; none writes into a run folder or changes an array it
is given. Plots are matplotlib figures the caller saves (or closes).

A run folder written by ``turbsph run`` holds ``<scene>.pvd`` and its frames,
``run.json``, ``timings.csv``, ``<obstacle>.vtp`` surfaces where the scene has
obstacles, and ``<scene>_kernels.pvd`` where ``turbulence.kernel_output`` is on.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from turbsph.vtk_io import Series, read_series
from turbsph.vtk_io.reader import grid_arrays, grid_field_data
from turbsph.vtk_io.series import frame_index_from_name

SCALES = ("large", "normal", "small")
SCALE_UNITS = {"large": "1/s", "normal": "1/s", "small": "m/s^3"}  # omega_S = |div tau| |curl u'| (Eq. 11)
KERNEL_SUFFIX = "_kernels"


class PipelineError(ValueError):
    """A run folder or option that a pipeline cannot use (the message says what to change)."""


# ---------------------------------------------------------------- run folders


def run_record(run_dir: str | os.PathLike, *, missing_ok: bool = False) -> dict:
    """Return the run's ``run.json`` (the scene as run, device, particle counts).

    Parameters
    ----------
    missing_ok : bool
        Return ``{}`` where there is no ``run.json`` yet (a run still in progress writes it at the end).

    Raises
    ------
    PipelineError
        If the folder has no readable ``run.json`` (and ``missing_ok`` is false), or it is not JSON.
    """
    path = Path(run_dir) / "run.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        if missing_ok:
            return {}
        raise PipelineError(f"{run_dir}: no run.json (is this a folder written by 'turbsph run'?)") from None
    except (OSError, ValueError) as err:
        raise PipelineError(f"{path}: cannot read the run record ({err})") from None


def series_path(run_dir: str | os.PathLike, *, kernels: bool = False) -> Path:
    """Return the particle series (or, with ``kernels``, the instant-kernel series) of a run folder.

    The scene name in ``run.json`` picks ``<name>.pvd`` / ``<name>_kernels.pvd``;
    without a record, the folder's one ``.pvd`` that is not a kernel series.

    Raises
    ------
    PipelineError
        If the folder or the series does not exist.
    """
    folder = Path(run_dir)
    if not folder.is_dir():
        raise PipelineError(f"{run_dir}: not a folder")
    name = run_record(folder, missing_ok=True).get("scene", {}).get("name")
    if name:
        path = folder / f"{name}{KERNEL_SUFFIX if kernels else ''}.pvd"
        if path.is_file():
            return path
    candidates = sorted(p for p in folder.glob("*.pvd") if p.stem.endswith(KERNEL_SUFFIX) == kernels and not p.stem.endswith("_surface"))
    if len(candidates) == 1:
        return candidates[0]
    what = "instant-kernel series (*_kernels.pvd; run the scene with --set turbulence.kernel_output=true)" if kernels else "particle series (.pvd)"
    if not candidates:
        raise PipelineError(f"{run_dir}: no {what}")
    raise PipelineError(f"{run_dir}: several candidates for the {what}: {', '.join(p.name for p in candidates)}")


def read_run(run_dir: str | os.PathLike, *, kernels: bool = False) -> Series:
    """Open the particle series (or the instant-kernel series) of a run folder, read-only."""
    return read_series(series_path(run_dir, kernels=kernels))


def read_obstacles(run_dir: str | os.PathLike) -> list:
    """Return the obstacle surfaces the scene wrote beside its series, as pyvista PolyData (may be empty).

    Not the domain walls (``<scene>_domain.vtp``, written by ``turbsph run`` for ParaView).
    """
    import pyvista

    folder = Path(run_dir)
    record = run_record(folder, missing_ok=True)
    names = [obstacle.get("name") for obstacle in record.get("scene", {}).get("obstacles", [])]
    if "obstacle_files" in record:  # run.json lists the files turbsph run wrote
        paths = [folder / name for name in record["obstacle_files"]]
    else:
        paths = [folder / f"{name}.vtp" for name in names if name] or [
            p for p in sorted(folder.glob("*.vtp")) if p.name != record.get("domain_walls") and not p.stem.endswith("_domain")]
    return [pyvista.read(path) for path in paths if path.is_file()]


def is_method_run(record: Mapping) -> bool:
    """Whether a run record has any term of the paper's method on (Hermite or a vorticity scale with k > 0)."""
    turbulence = record.get("scene", {}).get("turbulence", {})
    return bool(turbulence.get("hermite")) or any(float(turbulence.get(scale, {}).get("k", 0.0)) > 0.0 for scale in SCALES)


def run_label(record: Mapping, *, default: str = "run") -> str:
    """A short label: ``conventional SPH`` or ``our method (Hermite, k_L=0.5, k_N=1, k_S=0.05)``; ``default`` without a record."""
    if not record:
        return default
    if not is_method_run(record):
        return "conventional SPH"
    turbulence = record.get("scene", {}).get("turbulence", {})
    parts = ["Hermite"] if turbulence.get("hermite") else []
    parts += [f"k_{scale[0].upper()}={float(turbulence[scale]['k']):g}" for scale in SCALES
              if float(turbulence.get(scale, {}).get("k", 0.0)) > 0.0]
    return f"our method ({', '.join(parts)})"


def domain_bounds(record: Mapping) -> tuple[np.ndarray, np.ndarray] | None:
    """The scene's domain box (lo, hi) from a run record, or None."""
    domain = record.get("scene", {}).get("domain")
    if not domain:
        return None
    return np.asarray(domain["lo"], dtype=np.float64), np.asarray(domain["hi"], dtype=np.float64)


# ---------------------------------------------------------------- frames


def frame_numbers(series: Series) -> list[int]:
    """The frame number of each file of a series (from its file name; the position where the name has none)."""
    prefix = series.source.stem if series.source is not None and series.source.suffix == ".pvd" else None
    numbers = []
    for position, path in enumerate(series.files):
        number = frame_index_from_name(prefix, path.name) if prefix else None
        numbers.append(position if number is None else number)
    return numbers


def frame_position(series: Series, frame: int) -> int:
    """Position in ``series`` of frame number ``frame`` (negative: counted from the last frame).

    Raises
    ------
    PipelineError
        If the series has no such frame (the message gives the range it has).
    """
    numbers = frame_numbers(series)
    if not numbers:
        raise PipelineError(f"{series.source}: the series has no frames")
    if frame < 0:
        if -frame > len(numbers):
            raise PipelineError(f"{series.source}: frame {frame} does not exist ({len(numbers)} frames)")
        return len(numbers) + frame
    try:
        return numbers.index(frame)
    except ValueError:
        raise PipelineError(
            f"{series.source}: no frame {frame} (the series has frames {numbers[0]}..{numbers[-1]}); pick others with --frames"
        ) from None


def frame_number(series: Series, frame: int) -> int:
    """The frame number that ``frame`` (possibly negative) refers to."""
    return frame_numbers(series)[frame_position(series, frame)]


def read_frame(series: Series, frame: int, *, fields: Iterable[str] = ()) -> tuple[dict[str, np.ndarray], dict]:
    """Read frame number ``frame``: (point arrays incl. ``points``, field data).

    Parameters
    ----------
    fields : iterable of str
        Point fields the caller needs; a missing one raises PipelineError naming the fields present.
    """
    position = frame_position(series, frame)
    grid = series.vtk_frame(position)  # one read for both
    arrays = grid_arrays(grid)
    missing = [name for name in fields if name not in arrays]
    if missing:
        present = ", ".join(sorted(name for name in arrays if name != "points"))
        raise PipelineError(f"{series.files[position]}: no field {', '.join(missing)} (it has {present})")
    return arrays, grid_field_data(grid)


# ---------------------------------------------------------------- numbers


def particle_volumes(arrays: Mapping[str, np.ndarray], *, particle_mass: float) -> np.ndarray:
    """Per-particle volume m / rho (m^3)."""
    return float(particle_mass) / np.asarray(arrays["density"], dtype=np.float64)


def kinetic_energy(arrays: Mapping[str, np.ndarray], *, particle_mass: float) -> float:
    """Total kinetic energy 1/2 m sum |u|^2 of a frame (J)."""
    velocity = np.asarray(arrays["velocity"], dtype=np.float64)
    return 0.5 * float(particle_mass) * float(np.sum(velocity * velocity))


def enstrophy(arrays: Mapping[str, np.ndarray], *, particle_mass: float, scale: str) -> float:
    """Enstrophy of one vorticity scale: sum |omega|^2 m / rho (omega's unit squared times m^3).

    Raises
    ------
    KeyError
        If the frame has no ``vorticity_<scale>_magnitude`` field.
    """
    magnitude = np.asarray(arrays[f"vorticity_{scale}_magnitude"], dtype=np.float64)
    return float(np.sum(magnitude * magnitude * particle_volumes(arrays, particle_mass=particle_mass)))


def energy_table(series: Series, *, frames: Sequence[int] | None = None) -> dict[str, np.ndarray]:
    """Kinetic energy and per-scale enstrophy of every frame (or of ``frames``).

    Returns
    -------
    dict of str to ndarray
        ``frame``, ``time``, ``particles``, ``kinetic_energy`` and ``enstrophy_<scale>``
        for each scale (NaN where the frame has no such field).
    """
    numbers = frame_numbers(series) if frames is None else [frame_number(series, f) for f in frames]
    rows: dict[str, list] = {key: [] for key in ("frame", "time", "particles", "kinetic_energy", *(f"enstrophy_{s}" for s in SCALES))}
    for number in numbers:
        arrays, fields = read_frame(series, number)
        mass = float(fields.get("particle_mass", np.nan))
        rows["frame"].append(number)
        rows["time"].append(float(fields.get("time", series.times[frame_position(series, number)])))
        rows["particles"].append(len(arrays["points"]))
        rows["kinetic_energy"].append(kinetic_energy(arrays, particle_mass=mass) if len(arrays["points"]) else 0.0)
        for scale in SCALES:
            present = f"vorticity_{scale}_magnitude" in arrays
            rows[f"enstrophy_{scale}"].append(enstrophy(arrays, particle_mass=mass, scale=scale) if present else np.nan)
    return {key: np.asarray(values, dtype=np.int64 if key in ("frame", "particles") else np.float64) for key, values in rows.items()}


def vorticity_scales(series: Series, *, frame: int = -1) -> list[str]:
    """The vorticity scales a series carries (looked up in one frame)."""
    arrays = series.arrays(frame_position(series, frame))
    return [scale for scale in SCALES if f"vorticity_{scale}_magnitude" in arrays]


def vorticity_histograms(series: Series, *, scales: Sequence[str], bins: int = 40, frames: Sequence[int] | None = None,
                         max_value: float | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Histograms of |omega| of each scale in every frame, on bins shared by all frames of a scale.

    Parameters
    ----------
    scales : sequence of {"large", "normal", "small"}
    bins : int
        Number of equal bins from 0 to the upper edge.
    max_value : float, optional
        Upper edge; default the largest magnitude of the scale over the frames (1 if all are 0).

    Returns
    -------
    dict of scale to dict
        ``frame`` (f,), ``time`` (f,), ``edges`` (bins + 1,), ``counts`` (f, bins) particles per bin,
        ``p95`` (f,) the 95th percentile per frame.
    """
    numbers = frame_numbers(series) if frames is None else [frame_number(series, f) for f in frames]
    names = {scale: f"vorticity_{scale}_magnitude" for scale in scales}
    values: dict[str, list[np.ndarray]] = {scale: [] for scale in scales}
    times = []
    for number in numbers:  # each frame read once for every scale
        arrays, fields = read_frame(series, number, fields=names.values())
        times.append(float(fields.get("time", 0.0)))
        for scale, name in names.items():
            values[scale].append(np.asarray(arrays[name], dtype=np.float64))
    result = {}
    for scale in scales:
        top = max_value if max_value is not None else max((float(v.max()) for v in values[scale] if v.size), default=0.0)
        edges = np.linspace(0.0, top if top > 0 else 1.0, bins + 1)
        counts = np.stack([np.histogram(np.clip(v, 0.0, edges[-1]), bins=edges)[0] for v in values[scale]]) if numbers else np.zeros((0, bins), np.int64)
        p95 = np.asarray([np.percentile(v, 95) if v.size else np.nan for v in values[scale]])
        result[scale] = {"frame": np.asarray(numbers, np.int64), "time": np.asarray(times), "edges": edges, "counts": counts, "p95": p95}
    return result


# ---------------------------------------------------------------- plots


def plot_energy(tables: Mapping[str, Mapping[str, np.ndarray]]):
    """Kinetic energy over time, one line per run (``{label: energy_table}``); returns a matplotlib Figure."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(6.4, 4.0), dpi=100, layout="constrained")
    axes = figure.add_subplot()
    for label, table in tables.items():
        axes.plot(table["time"], table["kinetic_energy"], marker="." if len(table["time"]) < 30 else None, label=label)
    axes.set_xlabel("time (s)")
    axes.set_ylabel("kinetic energy (J)")
    axes.set_title("Kinetic energy  1/2 m sum |u|^2")
    axes.grid(alpha=0.3)
    axes.legend(fontsize=8)
    return figure


def plot_enstrophy(tables: Mapping[str, Mapping[str, np.ndarray]]):
    """Enstrophy per scale over time (one panel per scale, one line per run); returns a matplotlib Figure."""
    from matplotlib.figure import Figure

    scales = [s for s in SCALES if any(np.isfinite(t[f"enstrophy_{s}"]).any() for t in tables.values())]
    figure = Figure(figsize=(4.0 * max(len(scales), 1), 3.6), dpi=100, layout="constrained")
    if not scales:
        axes = figure.add_subplot()
        axes.text(0.5, 0.5, "no vorticity fields in these runs\n(conventional SPH)", ha="center", va="center", transform=axes.transAxes)
        axes.set_axis_off()
        return figure
    for position, scale in enumerate(scales):
        axes = figure.add_subplot(1, len(scales), position + 1)
        for label, table in tables.items():
            if np.isfinite(table[f"enstrophy_{scale}"]).any():
                axes.plot(table["time"], table[f"enstrophy_{scale}"], label=label)
        axes.set_title(f"{scale} scale")
        axes.set_xlabel("time (s)")
        axes.set_ylabel(f"sum |omega|^2 m/rho  (({SCALE_UNITS[scale]})^2 m^3)")
        axes.grid(alpha=0.3)
        axes.legend(fontsize=7)
    figure.suptitle("Enstrophy per vorticity scale")
    return figure


def plot_histograms(histograms: Mapping[str, Mapping[str, np.ndarray]], *, title: str = ""):
    """Vorticity-magnitude histograms over time as heat maps, one per scale (``{scale: histogram}``)."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(4.2 * max(len(histograms), 1), 3.6), dpi=100, layout="constrained")
    for position, (scale, hist) in enumerate(histograms.items()):
        axes = figure.add_subplot(1, len(histograms), position + 1)
        times, edges = hist["time"], hist["edges"]
        step = np.diff(times).mean() if len(times) > 1 else 1.0
        t_edges = np.concatenate([times - step / 2, [times[-1] + step / 2]]) if len(times) else np.array([0.0, 1.0])
        image = axes.pcolormesh(t_edges, edges, np.log10(1.0 + hist["counts"].T), cmap="viridis", shading="flat")
        axes.plot(times, hist["p95"], color="white", lw=1.0, ls="--", label="95th percentile")
        axes.set_title(f"|omega_{scale[0].upper()}| ({SCALE_UNITS[scale]})")
        axes.set_xlabel("time (s)")
        axes.set_ylabel("magnitude")
        axes.legend(fontsize=7, loc="upper right")
        figure.colorbar(image, ax=axes, label="log10(1 + particles)")
    if title:
        figure.suptitle(title)
    return figure


# ---------------------------------------------------------------- CSV and the analyze verb


def write_csv(path: str | os.PathLike, rows: Sequence[Mapping[str, object]]) -> Path:
    """Write dict rows as CSV (columns from the first row; NaN as an empty cell); return the path."""
    path = Path(path)
    with open(path, "w", newline="") as handle:
        if not rows:
            return path
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({key: _csv_value(value) for key, value in row.items()})
    return path


def _csv_value(value: object) -> object:
    if isinstance(value, (float, np.floating)):
        return "" if not np.isfinite(value) else f"{float(value):.9g}"
    if isinstance(value, np.integer):
        return int(value)
    return value


def energy_rows(label: str, table: Mapping[str, np.ndarray]) -> list[dict]:
    """One CSV row per frame of an energy table, tagged with the run label."""
    keys = list(table)
    return [{"run": label, **{key: table[key][i] for key in keys}} for i in range(len(table["frame"]))]


def histogram_rows(label: str, scale: str, hist: Mapping[str, np.ndarray]) -> list[dict]:
    """Long-format CSV rows (run, scale, frame, time, bin_lo, bin_hi, count)."""
    edges = hist["edges"]
    return [
        {"run": label, "scale": scale, "frame": int(hist["frame"][f]), "time": float(hist["time"][f]),
         "bin_lo": float(edges[b]), "bin_hi": float(edges[b + 1]), "count": int(hist["counts"][f, b])}
        for f in range(len(hist["frame"])) for b in range(len(edges) - 1)
    ]


def boundary_distance(points: np.ndarray, record: Mapping, *, skip_faces: Sequence[str] = (), walls: bool = True,
                      obstacles: bool = True) -> np.ndarray:
    """Distance [m] from each point to the nearest solid boundary of the run's scene: the closed domain faces
    (except ``skip_faces``, e.g. ``("y-",)`` for the floor) and the box / sphere / cylinder obstacles
    (mesh obstacles have no analytic distance and are left out)."""
    scene = record.get("scene", {})
    x = np.asarray(points, dtype=np.float64)
    dist = np.full(len(x), np.inf)
    domain = scene.get("domain")
    if walls and domain and domain.get("walls", True):
        lo, hi = np.asarray(domain["lo"], float), np.asarray(domain["hi"], float)
        periodic = set(domain.get("periodic", []))
        open_faces = set(domain.get("open_faces", [])) | ({"y+"} if domain.get("open_top") else set()) | set(skip_faces)
        for a, axis in enumerate("xyz"):
            if axis in periodic:
                continue
            if f"{axis}-" not in open_faces:
                dist = np.minimum(dist, x[:, a] - lo[a])
            if f"{axis}+" not in open_faces:
                dist = np.minimum(dist, hi[a] - x[:, a])
    for ob in scene.get("obstacles", []) if obstacles else []:
        shape = ob.get("shape")
        if shape == "sphere":
            d = np.linalg.norm(x - np.asarray(ob["center"], float), axis=1) - float(ob["radius"])
        elif shape == "box":
            lo, hi = np.asarray(ob["lo"], float), np.asarray(ob["hi"], float)
            outside = np.maximum(np.maximum(lo - x, x - hi), 0.0)
            inside = np.minimum(x - lo, hi - x).min(axis=1)
            d = np.where((outside > 0).any(axis=1), np.linalg.norm(outside, axis=1), -inside)
        elif shape == "cylinder":
            a = "xyz".index(ob["axis"])
            base = np.asarray(ob["base"], float)
            rel = x - base
            along = rel[:, a]
            radial = np.linalg.norm(np.delete(rel, a, axis=1), axis=1) - float(ob["radius"])
            axial = np.maximum(-along, along - float(ob["height"]))
            d = np.where(axial > 0, np.hypot(np.maximum(radial, 0.0), axial), radial)
        else:
            continue  # mesh obstacles: no analytic distance; left out (documented)
        dist = np.minimum(dist, np.abs(d))
    return dist


def _ranks(values: np.ndarray) -> np.ndarray:
    """0-based ranks (ties in order of appearance), for Spearman's correlation as Pearson's of ranks."""
    r = np.empty(len(values))
    r[np.argsort(values, kind="stable")] = np.arange(len(values))
    return r


def scale_locality(series: Series, record: Mapping, *, frames: Sequence[int] | None = None, band: float | None = None) -> list[dict]:
    """Where each vorticity scale lives (the claims of the paper's Section 5.1), per frame.

    For each frame: per scale, the mean magnitude within ``band`` (default 2 H) of a wall (every closed
    domain face but the floor; ``wall_ratio_<scale>``) or of an obstacle (``obstacle_ratio_<scale>``) over the mean of the particles
    farther than ``band`` from both (> 1: concentrated there). The floor (the face
    gravity points to) is left out: a stream is a shallow sheet within 2 H of the floor almost everywhere,
    and the paper's bottom view looks through it. Then the Spearman rank
    correlation of |omega_L| with |omega_S| and of |omega_N| with |omega_S|; and the share of the top
    10 % of |omega_S| that is also in the top 10 % of |omega_L| (``top10_overlap_LS``; 0.1 when unrelated,
    below it when small-scale vorticity sits where large-scale is absent).
    """
    particles = record.get("scene", {}).get("particles", {})
    if band is None:
        band = 2.0 * float(particles.get("support_factor", 2.0)) * float(particles.get("spacing", 0.0))
    scales = vorticity_scales(series)
    numbers = frame_numbers(series) if frames is None else list(frames)
    gravity = np.asarray(record.get("scene", {}).get("gravity", [0.0, -9.81, 0.0]), dtype=np.float64)
    down = int(np.argmax(np.abs(gravity)))
    floor = "xyz"[down] + ("-" if gravity[down] <= 0 else "+")
    rows = []
    for frame in numbers:
        arrays, _ = read_frame(series, frame, fields=[f"vorticity_{s}_magnitude" for s in scales])
        x = arrays["points"]
        if len(x) < 10:
            continue
        near_wall = boundary_distance(x, record, skip_faces=(floor,), obstacles=False) < band
        near_obstacle = boundary_distance(x, record, walls=False) < band
        far = ~(near_wall | near_obstacle)
        row = {"frame": frame, "particles": len(x), "near_wall_share": float(near_wall.mean()), "near_obstacle_share": float(near_obstacle.mean())}
        mags = {s: np.asarray(arrays[f"vorticity_{s}_magnitude"], dtype=np.float64) for s in scales}
        for s, m in mags.items():
            inner = m[far].mean() if far.any() else np.nan
            for name, mask in (("wall", near_wall), ("obstacle", near_obstacle)):
                row[f"{name}_ratio_{s}"] = float(m[mask].mean() / inner) if mask.any() and inner > 0 else float("nan")
        if "small" in mags:
            rs = _ranks(mags["small"])
            for s in ("large", "normal"):
                if s in mags:
                    row[f"spearman_{s[0].upper()}S"] = float(np.corrcoef(_ranks(mags[s]), rs)[0, 1])
            if "large" in mags:
                top_s = mags["small"] >= np.quantile(mags["small"], 0.9)
                top_l = mags["large"] >= np.quantile(mags["large"], 0.9)
                row["top10_overlap_LS"] = float((top_s & top_l).sum() / max(top_s.sum(), 1))
        rows.append(row)
    return rows


def analyze_runs(run_dirs: Sequence[str | os.PathLike], out_dir: str | os.PathLike, *,
                 frames: Sequence[int] | None = None, bins: int = 40) -> list[Path]:
    """Kinetic energy, enstrophy per scale and vorticity histograms of one or more runs, as CSV and PNG.

    Writes ``energy.csv``, ``energy.png``, ``enstrophy.png``, ``vorticity_histograms.csv``,
    ``scale_locality.csv`` (:func:`scale_locality`) and ``vorticity_histograms_<run>.png`` (runs with
    vorticity fields) into ``out_dir``
    (created; never inside a run folder unless asked to).

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    labels = _unique_labels(run_dirs)
    tables, energy, hist_rows, locality, written = {}, [], [], [], []
    for run_dir, label in zip(run_dirs, labels):
        series = read_run(run_dir)
        table = energy_table(series, frames=frames)
        tables[label] = table
        energy.extend(energy_rows(label, table))
        scales = vorticity_scales(series)
        if scales:
            locality.extend({"run": label, **row} for row in scale_locality(series, run_record(run_dir, missing_ok=True), frames=frames))
            histograms = vorticity_histograms(series, scales=scales, bins=bins, frames=frames)
            for scale, hist in histograms.items():
                hist_rows.extend(histogram_rows(label, scale, hist))
            written.append(save_figure(plot_histograms(histograms, title=f"Vorticity magnitude over time: {label}"),
                                       out / f"vorticity_histograms_{_file_part(label)}.png"))
    written.append(write_csv(out / "energy.csv", energy))
    written.append(save_figure(plot_energy(tables), out / "energy.png"))
    written.append(save_figure(plot_enstrophy(tables), out / "enstrophy.png"))
    if hist_rows:
        written.append(write_csv(out / "vorticity_histograms.csv", hist_rows))
    if locality:
        written.append(write_csv(out / "scale_locality.csv", locality))
    return written


def _unique_labels(run_dirs: Sequence[str | os.PathLike]) -> list[str]:
    labels = []
    for run_dir in run_dirs:
        base = Path(run_dir).resolve().name or "run"
        label, k = base, 2
        while label in labels:
            label, k = f"{base}_{k}", k + 1
        labels.append(label)
    return labels


def _file_part(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in text)


def save_figure(figure, path: str | os.PathLike, *, dpi: float | None = None) -> Path:
    """Save a matplotlib Figure (format from the suffix) and return the path."""
    path = Path(path)
    figure.savefig(path, dpi=dpi or figure.dpi)
    return path
