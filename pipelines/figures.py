"""The paper's particle figures (3, 4, 5) and the run preview, rendered headless (pyvista off-screen).

Each figure function takes opened series (``turbsph.vtk_io.read_series`` or
``turbsph.pipelines.analysis.read_run``), never modifies them, and returns a
:class:`FigureResult`: the matplotlib figure, and for every panel the raw
render with the camera transform that made it, so a caller (or a test) can
project any particle to its pixel.

=========  ==========================================================================  =====================
figure     content                                                                     paper frames
=========  ==========================================================================  =====================
figure3    particles coloured by speed; rows frames, columns two runs                  455, 622
figure4    SPH particles and the instant kernels of the same frame, coloured by speed  77, 103
figure5    |omega| per scale (rows large/normal/small), viewed from below              87, 117, 147, 177
figure7    water surface, rows two runs, columns frames and the last one magnified     50, 100, 150
figure8    water surface with obstacles, rows two runs, one camera angle per column    50, 100, 150
=========  ==========================================================================  =====================

Colour maps run blue (low) to red (high), as in the paper; one colour range is
shared by every panel of a row, so panels of a row compare directly.

Figures 7 and 8 (the water surface) are in :mod:`.surface_figures`; cameras and rendering in
:mod:`.rendering`; the matplotlib layout and the helpers every figure shares in :mod:`.figure_layout`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from turbsph.vtk_io import Series

from .analysis import SCALE_UNITS, SCALES, frame_number, read_frame
from .figure_layout import (
    PAPER_FRAMES,
    Colorbar,
    FigureResult,
    check_frames,
    compose,
    data_bounds,
    frame_title,
    scene_name,
    shared_range,
    spacing_of,
)
from .rendering import DEFAULT_CMAP, Layer, Panel, View, point_size_for, points_layer, render, view_from_below, view_orbit


def particles_panel(arrays: Mapping[str, np.ndarray], fields: Mapping, name: str, *, view: View, panel_size: tuple[int, int],
                    clim: tuple[float, float], cmap: str, frame: int, **panel_fields) -> Panel:
    """One frame's particles coloured by ``arrays[name]`` over ``clim``, as touching spheres, rendered as a panel."""
    size = point_size_for(view, spacing=spacing_of(fields), height=panel_size[1])
    layer = points_layer(arrays["points"], scalars=arrays[name], clim=clim, cmap=cmap, point_size=size)
    return render([layer], view=view, window_size=panel_size, clim=clim, cmap=cmap, label=name, frame=frame,
                  time=float(fields.get("time", 0.0)), **panel_fields)


def figure5(series: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure5"], scales: Sequence[str] = SCALES,
            bounds=None, panel_size: tuple[int, int] | None = None, cmap: str = DEFAULT_CMAP,
            percentile: float = 99.5) -> FigureResult:
    """Figure 5: vorticity magnitude of each scale (rows) at several frames (columns), seen from below.

    Parameters
    ----------
    series : Series
        A run with ``vorticity_<scale>_magnitude`` fields.
    frames : sequence of int
        Frame numbers (negative: from the end); the paper's are 87, 117, 147, 177 of the stream.
    bounds : (lo, hi), optional
        Box the camera frames (the scene's domain); default the particles of these frames.
    panel_size : (int, int), optional
        Pixels per panel; default 360 wide, as high as the box seen from below (aspect 1..3).
    percentile : float
        Each row's colour range is 0..this percentile of the row's magnitudes (one range per row).
    """
    frames = check_frames(frames)
    names = [f"vorticity_{scale}_magnitude" for scale in scales]
    loaded = [read_frame(series, f, fields=names) for f in frames]
    box = bounds if bounds is not None else data_bounds([a["points"] for a, _ in loaded])
    if panel_size is None:
        extent = np.asarray(box[1], np.float64) - np.asarray(box[0], np.float64)
        panel_size = (360, int(round(360 / float(np.clip(extent[0] / max(extent[2], 1e-9), 1.0, 3.0)))))
    width, height = panel_size
    view = view_from_below(box, aspect=width / height)
    rows, bars = [], []
    for scale, name in zip(scales, names):
        clim = shared_range([a[name] for a, _ in loaded], percentile=percentile)
        row = []
        for frame, (arrays, fields) in zip(frames, loaded):
            row.append(particles_panel(arrays, fields, name, view=view, panel_size=panel_size, clim=clim, cmap=cmap,
                                       frame=frame_number(series, frame)))
        rows.append(row)
        bars.append(Colorbar(clim, cmap, f"|omega_{scale[0].upper()}| ({SCALE_UNITS[scale]})"))
    return compose(
        rows, row_labels=[f"{scale} scale" for scale in scales],
        column_labels=[frame_title(p.frame, p.time) for p in rows[0]], colorbars=bars, name="figure5",
        title=f"Multi-scale vorticity magnitude seen from below, {scene_name(series)}",
    )


def figure3(series_a: Series, series_b: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure3"],
            labels: Sequence[str] = ("conventional SPH", "our method"), bounds=None,
            panel_size: tuple[int, int] = (420, 280), cmap: str = DEFAULT_CMAP, percentile: float = 99.5,
            azimuth: float = 0.0, elevation: float = 15.0) -> FigureResult:
    """Figure 3: particles coloured by speed, two runs side by side (columns), one row per frame."""
    frames = check_frames(frames)
    width, height = panel_size
    loaded = [[read_frame(s, f, fields=("speed",)) for s in (series_a, series_b)] for f in frames]
    box = bounds if bounds is not None else data_bounds([a["points"] for pair in loaded for a, _ in pair])
    view = view_orbit(box, azimuth=azimuth, elevation=elevation, aspect=width / height)
    rows, bars, row_labels = [], [], []
    for frame, pair in zip(frames, loaded):
        clim = shared_range([a["speed"] for a, _ in pair], percentile=percentile)
        row = []
        for series, (arrays, fields) in zip((series_a, series_b), pair):
            row.append(particles_panel(arrays, fields, "speed", view=view, panel_size=panel_size, clim=clim, cmap=cmap,
                                       frame=frame_number(series, frame)))
        rows.append(row)
        bars.append(Colorbar(clim, cmap, "speed |u| (m/s)"))
        row_labels.append(frame_title(row[0].frame, row[0].time))
    return compose(rows, row_labels=row_labels, column_labels=list(labels), colorbars=bars, name="figure3",
                   title=f"Velocity magnitude, {scene_name(series_a)}")


def figure4(series: Series, kernels: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure4"], bounds=None,
            panel_size: tuple[int, int] = (420, 280), cmap: str = DEFAULT_CMAP, percentile: float = 99.5,
            azimuth: float = -30.0, elevation: float = 30.0) -> FigureResult:
    """Figure 4: the SPH particles (left) and the instant kernels of the same frame (right), coloured by speed.

    The kernels of frame n were sampled from the particles at the start of the frame (frame n - 1's
    positions); their velocities are the averages at frame n's time. Kernels are drawn as spheres of
    half the Poisson-disk distance (they never overlap), over the particles as small grey points.
    """
    import pyvista

    frames = check_frames(frames)
    width, height = panel_size
    particle_frames = [read_frame(series, f, fields=("speed",)) for f in frames]
    kernel_frames = [read_frame(kernels, frame_number(series, f), fields=("velocity",)) for f in frames]
    box = bounds if bounds is not None else data_bounds([a["points"] for a, _ in particle_frames])
    view = view_orbit(box, azimuth=azimuth, elevation=elevation, aspect=width / height)
    rows, bars, row_labels = [], [], []
    for frame, (arrays, fields), (k_arrays, k_fields) in zip(frames, particle_frames, kernel_frames):
        k_speed = np.linalg.norm(np.asarray(k_arrays["velocity"], np.float64), axis=1)
        clim = shared_range([arrays["speed"], k_speed], percentile=percentile)
        number, time = frame_number(series, frame), float(fields.get("time", 0.0))
        left = particles_panel(arrays, fields, "speed", view=view, panel_size=panel_size, clim=clim, cmap=cmap, frame=number,
                               title=f"{len(arrays['points']):,} SPH particles")
        size = point_size_for(view, spacing=spacing_of(fields), height=height)
        radius = 0.5 * float(k_fields.get("kernel_min_distance", 3.0 * spacing_of(fields)))
        centers = pyvista.PolyData(np.array(k_arrays["points"], dtype=np.float64).reshape(-1, 3))
        centers.point_data["speed"] = k_speed
        spheres = centers.glyph(geom=pyvista.Sphere(radius=radius, theta_resolution=16, phi_resolution=12), scale=False, orient=False) if centers.n_points else centers
        kernel_layer = Layer(spheres, np.asarray(spheres.point_data["speed"]) if spheres.n_points else None, clim, cmap, style="surface", specular=0.2)
        grey = points_layer(arrays["points"], color=(0.55, 0.55, 0.55), point_size=max(2.0, 0.4 * size))
        right = render([grey, kernel_layer], view=view, window_size=panel_size, clim=clim, cmap=cmap, label="speed",
                       frame=number, time=time, title=f"{len(k_speed):,} instant kernels (h_L = {float(k_fields.get('kernel_radius', 0.0)):.3g} m)")
        rows.append([left, right])
        bars.append(Colorbar(clim, cmap, "speed (m/s)"))
        row_labels.append(frame_title(number, time))
    return compose(rows, row_labels=row_labels, column_labels=["SPH particles", "instant kernels (large scale)"],
                   colorbars=bars, name="figure4", title=f"Instant kernels generated at the fluid volumes, {scene_name(series)}")


def preview_image(frame_file: str | os.PathLike, out: str | os.PathLike, *, domain=None, spacing: float | None = None,
                  window_size: tuple[int, int] = (960, 600), cmap: str = DEFAULT_CMAP) -> Path:
    """A PNG of one frame: particles coloured by speed, the domain box as a wireframe, seen from the front and above.

    ``turbsph run --preview`` writes it for the last frame. ``domain`` is (lo, hi); without it the particles' bounds.
    """
    import pyvista
    from matplotlib import image as mpimg

    grid = pyvista.read(str(frame_file))
    points = np.asarray(grid.points, dtype=np.float64)
    speed = np.asarray(grid.point_data["speed"], dtype=np.float64) if "speed" in grid.point_data else None
    box = (np.asarray(domain[0], np.float64), np.asarray(domain[1], np.float64)) if domain is not None else data_bounds([points])
    aspect = window_size[0] / window_size[1]
    view = view_orbit(box, azimuth=-30.0, elevation=25.0, aspect=aspect)
    height = window_size[1]
    size = point_size_for(view, spacing=spacing, height=height) if spacing else 4.0
    clim = shared_range([speed]) if speed is not None and len(speed) else None
    layers = [points_layer(points, scalars=speed, clim=clim, cmap=cmap, point_size=size)]
    outline = pyvista.Box(bounds=(box[0][0], box[1][0], box[0][1], box[1][1], box[0][2], box[1][2])).extract_all_edges()
    layers.append(Layer(outline, None, None, cmap, (0.3, 0.3, 0.3), "wireframe", line_width=1.5))
    panel = render(layers, view=view, window_size=window_size)
    target = Path(out)
    mpimg.imsave(target, panel.image)
    return target
