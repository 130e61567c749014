"""The water-surface figures (Figures 7 and 8): particles splatted to a colour field, its iso-surface, the scene around it."""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from turbsph.vtk_io import Series

from .analysis import frame_number, read_frame
from .figure_layout import PAPER_FRAMES, FigureResult, check_frames, compose, data_bounds, frame_title, scene_name, spacing_of
from .rendering import EMITTER, FLOOR, OBSTACLE, WATER, Layer, render, unit, view_orbit, zoom_view


def _cubic_spline(q: np.ndarray) -> np.ndarray:
    """Cubic spline shape on support 1 (times 8 / (pi H^3) in 3D)."""
    inner = q * q * (6.0 * q - 6.0) + 1.0
    outer = 1.0 - np.minimum(q, 1.0)
    return np.where(q <= 0.5, inner, 2.0 * outer * outer * outer)


def splat_particles(points: np.ndarray, *, spacing: float, values: Mapping[str, np.ndarray] | None = None,
                    radius_factor: float = 2.0, cell_factor: float = 0.5, chunk: int = 1024):
    """Splat particles onto a grid: the colour field c = sum_j d^3 W(x - x_j, H) (about 1 inside the water).

    Parameters
    ----------
    points : ndarray (n, 3)
    spacing : float
        Particle spacing d (m); the splat support is H = ``radius_factor`` d, the grid cell ``cell_factor`` d.
    values : dict of str to ndarray (n,), optional
        Fields carried to the grid as kernel-weighted (Shepard) averages.

    Returns
    -------
    pyvista.ImageData
        Point data ``colour`` and each of ``values``.
    """
    import pyvista

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    support, cell = radius_factor * spacing, cell_factor * spacing
    lo = pts.min(axis=0) - support - cell
    dims = np.ceil((pts.max(axis=0) + support + cell - lo) / cell).astype(np.int64) + 1
    reach = int(math.ceil(support / cell))
    steps = np.arange(-reach, reach + 1)
    offsets = np.stack(np.meshgrid(steps, steps, steps, indexing="ij"), axis=-1).reshape(-1, 3)
    offsets = offsets[np.linalg.norm(offsets, axis=1) * cell < support + math.sqrt(3.0) * cell]
    base = np.floor((pts - lo) / cell).astype(np.int64)
    fraction = (pts - (lo + base * cell)).astype(np.float32)  # particle position inside its cell
    base_flat = base[:, 0] + dims[0] * (base[:, 1] + dims[1] * base[:, 2])
    offset_flat = offsets[:, 0] + dims[0] * (offsets[:, 1] + dims[1] * offsets[:, 2])
    offset_metres = (offsets * cell).astype(np.float32)
    size = int(np.prod(dims))
    colour = np.zeros(size)
    carried = {name: np.zeros(size) for name in (values or {})}
    weight_norm = spacing**3 * 8.0 / (math.pi * support**3)
    for start in range(0, len(pts), chunk):
        delta = offset_metres[None, :, :] - fraction[start:start + chunk, None, :]
        q = np.sqrt(np.einsum("ijk,ijk->ij", delta, delta)) * np.float32(1.0 / support)
        weights = weight_norm * _cubic_spline(q)
        flat = (base_flat[start:start + chunk, None] + offset_flat[None, :]).reshape(-1)
        colour += np.bincount(flat, weights.reshape(-1), minlength=size)
        for name, value in (values or {}).items():
            local = np.asarray(value, dtype=np.float64)[start:start + chunk, None] * weights
            carried[name] += np.bincount(flat, local.reshape(-1), minlength=size)
    grid = pyvista.ImageData(dimensions=tuple(int(d) for d in dims), spacing=(cell,) * 3, origin=tuple(lo))
    grid.point_data["colour"] = colour
    for name, total in carried.items():
        grid.point_data[name] = np.divide(total, colour, out=np.zeros(size), where=colour > 1e-12)
    return grid


def water_surface(points: np.ndarray, *, spacing: float, values: Mapping[str, np.ndarray] | None = None,
                  level: float = 0.5, radius_factor: float = 2.0, cell_factor: float = 0.5):
    """The water surface of a particle frame: the ``level`` iso-surface of the splatted colour field.

    Returns
    -------
    pyvista.PolyData
        Triangles with normals and the ``values`` fields interpolated onto the surface
        (empty when there are no particles).
    """
    import pyvista

    if len(np.asarray(points).reshape(-1, 3)) == 0:
        return pyvista.PolyData()
    grid = splat_particles(points, spacing=spacing, values=values, radius_factor=radius_factor, cell_factor=cell_factor)
    surface = grid.contour([level], scalars="colour")
    return surface.compute_normals(auto_orient_normals=False) if surface.n_points else surface


def surface_layers(arrays: Mapping[str, np.ndarray], fields: Mapping, *, domain=None, obstacles: Sequence = (),
                   emitters: Sequence[Mapping] = (), color=WATER) -> list[Layer]:
    """The water surface of a frame, with the domain floor and outline, obstacles and emitters."""
    import pyvista

    spacing = spacing_of(fields)
    layers = []
    if domain is not None:
        lo, hi = np.asarray(domain[0], np.float64), np.asarray(domain[1], np.float64)
        floor = pyvista.Plane(center=(0.5 * (lo[0] + hi[0]), lo[1] - 1e-3, 0.5 * (lo[2] + hi[2])), direction=(0, 1, 0),
                              i_size=hi[2] - lo[2], j_size=hi[0] - lo[0])
        layers.append(Layer(floor, color=FLOOR, style="surface", ambient=0.75))
        layers.append(Layer(pyvista.Box(bounds=(lo[0], hi[0], lo[1], hi[1], lo[2], hi[2])).outline(), color=(0.45, 0.45, 0.45), style="wireframe"))
    for obstacle in obstacles:
        layers.append(Layer(obstacle, color=OBSTACLE, style="surface", specular=0.3))
    for emitter in emitters:
        direction = unit(emitter["direction"])
        cylinder = pyvista.Cylinder(center=np.asarray(emitter["center"], np.float64) + direction * 2 * spacing, direction=direction,
                                    radius=float(emitter["radius"]) * 1.15, height=4 * spacing)
        layers.append(Layer(cylinder, color=EMITTER, style="surface", specular=0.3))
    surface = water_surface(arrays["points"], spacing=spacing)
    layers.append(Layer(surface, color=tuple(color), style="surface", specular=0.4))
    return layers


def fastest_centre(arrays: Mapping[str, np.ndarray], *, fraction: float = 0.05) -> np.ndarray:
    """The centroid of the fastest ``fraction`` of the particles (where the magnified panel looks)."""
    speed = np.asarray(arrays["speed"], np.float64)
    if speed.size == 0:
        return np.zeros(3)
    count = max(1, int(round(fraction * speed.size)))
    return np.asarray(arrays["points"], np.float64)[np.argsort(speed)[-count:]].mean(axis=0)


def figure7(series_a: Series, series_b: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure7"],
            labels: Sequence[str] = ("conventional SPH", "our method"), domain=None, obstacles: Sequence = (),
            panel_size: tuple[int, int] = (360, 240), magnify: float = 2.5, azimuth: float = -25.0,
            elevation: float = 28.0) -> FigureResult:
    """Figure 7: the water surface of two runs (rows) at several frames, then the last frame magnified.

    The magnified panel is the same camera ``magnify`` times closer to the fastest 5 % of the second
    run's particles at the last frame (the same camera for both rows).
    """
    frames = check_frames(frames)
    width, height = panel_size
    loaded = [[read_frame(s, f, fields=("speed",)) for f in frames] for s in (series_a, series_b)]
    box = domain if domain is not None else data_bounds([a["points"] for run in loaded for a, _ in run])
    view = view_orbit(box, azimuth=azimuth, elevation=elevation, aspect=width / height)
    close = zoom_view(view, center=fastest_centre(loaded[1][-1][0]), factor=magnify)
    rows = []
    for series, run in zip((series_a, series_b), loaded):
        row = []
        for frame, (arrays, fields) in zip(frames, run):
            layers = surface_layers(arrays, fields, domain=domain, obstacles=obstacles)
            row.append(render(layers, view=view, window_size=panel_size, frame=frame_number(series, frame),
                              time=float(fields.get("time", 0.0))))
        row.append(render(layers, view=close, window_size=panel_size, frame=row[-1].frame, time=row[-1].time,
                          title=f"x{magnify:g}"))
        rows.append(row)
    column_labels = [frame_title(p.frame, p.time) for p in rows[0][:-1]] + [f"frame {rows[0][-1].frame} (magnified)"]
    return compose(rows, row_labels=list(labels), column_labels=column_labels, name="figure7",
                   title=f"Water surface, {scene_name(series_a)}")


DEFAULT_FIGURE8_ANGLES = ((-35.0, 28.0), (35.0, 50.0), (-75.0, 18.0))


def figure8(series_a: Series, series_b: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure8"],
            labels: Sequence[str] = ("conventional SPH", "our method"), domain=None, obstacles: Sequence = (),
            emitters: Sequence[Mapping] = (), angles: Sequence[tuple[float, float]] = DEFAULT_FIGURE8_ANGLES,
            panel_size: tuple[int, int] = (360, 240)) -> FigureResult:
    """Figure 8: the water surface of two runs (rows), one camera angle (azimuth, elevation) per column."""
    frames = check_frames(frames)
    width, height = panel_size
    loaded = [[read_frame(s, f) for f in frames] for s in (series_a, series_b)]
    box = domain if domain is not None else data_bounds([a["points"] for run in loaded for a, _ in run])
    views = [view_orbit(box, azimuth=angles[i % len(angles)][0], elevation=angles[i % len(angles)][1], aspect=width / height)
             for i in range(len(frames))]
    rows = []
    for series, run in zip((series_a, series_b), loaded):
        row = []
        for frame, view, (arrays, fields) in zip(frames, views, run):
            layers = surface_layers(arrays, fields, domain=domain, obstacles=obstacles, emitters=emitters)
            row.append(render(layers, view=view, window_size=panel_size, frame=frame_number(series, frame),
                              time=float(fields.get("time", 0.0))))
        rows.append(row)
    column_labels = [f"{frame_title(p.frame, p.time)}, view {i + 1}" for i, p in enumerate(rows[0])]
    return compose(rows, row_labels=list(labels), column_labels=column_labels, name="figure8",
                   title=f"Water surface from three camera angles, {scene_name(series_a)}")
