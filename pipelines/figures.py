"""The paper's figures from turbsph runs, rendered headless (pyvista off-screen) and laid out with matplotlib.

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
"""

from __future__ import annotations

import math
import os
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from turbsph.vtk_io import Series

from .analysis import SCALE_UNITS, SCALES, PipelineError, frame_number, read_frame

DEFAULT_CMAP = "jet"  # the paper: blue low, red high ("turbo" is the perceptually smoother option)
BACKGROUND = (1.0, 1.0, 1.0)
WATER = (0.30, 0.55, 0.85)
OBSTACLE = (0.93, 0.93, 0.93)
EMITTER = (0.10, 0.25, 0.85)
FLOOR = (0.80, 0.80, 0.78)

PAPER_FRAMES = {
    "figure3": (455, 622),
    "figure4": (77, 103),
    "figure5": (87, 117, 147, 177),
    "figure7": (50, 100, 150),
    "figure8": (50, 100, 150),
}


# ---------------------------------------------------------------- cameras


@dataclass(frozen=True)
class View:
    """A perspective camera (metres, degrees).

    Attributes
    ----------
    position, focal_point, view_up : tuple of float
        As for ``vtkCamera``.
    view_angle : float
        Vertical field of view in degrees.
    """

    position: tuple[float, float, float]
    focal_point: tuple[float, float, float]
    view_up: tuple[float, float, float]
    view_angle: float = 30.0

    @property
    def distance(self) -> float:
        """Camera-to-focal-point distance (m)."""
        return float(np.linalg.norm(np.subtract(self.position, self.focal_point)))


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def fit_view(bounds: tuple[Sequence[float], Sequence[float]], *, direction: Sequence[float], view_up: Sequence[float],
             aspect: float, view_angle: float = 30.0, margin: float = 1.06) -> View:
    """A camera looking along ``direction`` that frames the box ``bounds = (lo, hi)``.

    Parameters
    ----------
    direction : vector
        From the camera towards the box centre.
    view_up : vector
        Up on screen (made orthogonal to ``direction``).
    aspect : float
        Image width / height.
    margin : float
        Extra room around the box (1 = tight).
    """
    lo, hi = np.asarray(bounds[0], np.float64), np.asarray(bounds[1], np.float64)
    forward = _unit(direction)
    up = _unit(np.asarray(view_up, np.float64) - np.dot(view_up, forward) * forward)
    right = np.cross(forward, up)
    center = 0.5 * (lo + hi)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - center
    tan_half = math.tan(math.radians(view_angle) / 2.0)
    # every corner inside the frustum: |c.right| <= (D - c.fwd) tan * aspect, |c.up| <= (D - c.fwd) tan
    need = [abs(c @ right) / (tan_half * aspect) + c @ forward for c in corners]
    need += [abs(c @ up) / tan_half + c @ forward for c in corners]
    distance = margin * max(max(need), 1e-6)
    return View(tuple(center - distance * forward), tuple(center), tuple(up), view_angle)


def view_from_below(bounds, *, aspect: float, margin: float = 1.04) -> View:
    """The Figure-5 camera: under the floor looking up (+y), +x to the right, +z up on screen."""
    return fit_view(bounds, direction=(0.0, 1.0, 0.0), view_up=(0.0, 0.0, 1.0), aspect=aspect, margin=margin)


def view_orbit(bounds, *, azimuth: float, elevation: float, aspect: float, margin: float = 1.04) -> View:
    """A camera on a sphere around the box: azimuth 0 is the +z side, positive azimuth towards +x; elevation up."""
    az, el = math.radians(azimuth), math.radians(elevation)
    eye = np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])
    return fit_view(bounds, direction=-eye, view_up=(0.0, 1.0, 0.0), aspect=aspect, margin=margin)


def zoom_view(view: View, *, center: Sequence[float], factor: float) -> View:
    """The same viewing direction moved towards ``center``, ``factor`` times closer."""
    offset = np.subtract(view.position, view.focal_point) / float(factor)
    return View(tuple(np.asarray(center, np.float64) + offset), tuple(np.asarray(center, np.float64)), view.view_up, view.view_angle)


def pixels_per_metre(view: View, *, height: int) -> float:
    """Screen pixels per metre at the focal distance."""
    return height / (2.0 * view.distance * math.tan(math.radians(view.view_angle) / 2.0))


def point_size_for(view: View, *, spacing: float, height: int, scale: float = 1.15) -> float:
    """Point-sprite diameter (pixels) that makes particles of ``spacing`` touch at the focal distance."""
    return float(np.clip(scale * spacing * pixels_per_metre(view, height=height), 2.0, 40.0))


# ---------------------------------------------------------------- rendering


@dataclass(frozen=True)
class Layer:
    """One thing to draw.

    Attributes
    ----------
    mesh : pyvista.DataSet
        Points (``style="points"``) or a surface.
    scalars : ndarray, optional
        One value per point of ``mesh``, mapped through ``cmap`` over ``clim``; else ``color``.
    style : {"points", "surface", "wireframe"}
        Points are drawn as shaded spheres of ``point_size`` pixels.
    """

    mesh: object
    scalars: np.ndarray | None = None
    clim: tuple[float, float] | None = None
    cmap: str = DEFAULT_CMAP
    color: tuple[float, float, float] = WATER
    style: str = "points"
    point_size: float = 6.0
    opacity: float = 1.0
    specular: float = 0.0
    line_width: float = 1.0
    ambient: float = 0.2


def points_layer(points: np.ndarray, *, scalars: np.ndarray | None = None, clim=None, cmap: str = DEFAULT_CMAP,
                 color=WATER, point_size: float = 6.0) -> Layer:
    """A layer of particles (copies the arrays: the caller's stay untouched)."""
    import pyvista

    mesh = pyvista.PolyData(np.array(points, dtype=np.float64).reshape(-1, 3))
    values = None if scalars is None else np.array(scalars, dtype=np.float64).reshape(-1)
    return Layer(mesh, values, clim, cmap, tuple(color), "points", point_size)


@dataclass(frozen=True)
class Panel:
    """One rendered image and the camera transform that produced it.

    Attributes
    ----------
    image : ndarray (h, w, 3) uint8
        Row 0 is the top of the image.
    projection : ndarray (4, 4)
        World to normalised device coordinates (``vtkCamera.GetCompositeProjectionTransformMatrix``).
    clim, cmap, label
        The colour mapping of the panel's data (None where it is a uniform colour).
    """

    image: np.ndarray
    projection: np.ndarray
    view: View
    title: str = ""
    clim: tuple[float, float] | None = None
    cmap: str = DEFAULT_CMAP
    label: str = ""
    frame: int | None = None
    time: float | None = None

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return int(self.image.shape[1]), int(self.image.shape[0])

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (n, 3) to (column, row, depth): image pixel coordinates (row 0 at the top) and NDC depth.

        Equals the renderer's world-to-display transform, with display y flipped to image rows.
        """
        width, height = self.size
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        homogeneous = np.c_[pts, np.ones(len(pts))] @ self.projection.T
        ndc = homogeneous[:, :3] / homogeneous[:, 3:4]
        column = (ndc[:, 0] + 1.0) * 0.5 * width
        row = height - (ndc[:, 1] + 1.0) * 0.5 * height
        return np.c_[column, row, ndc[:, 2]]


def headless_environment() -> None:
    """Prefer VTK's EGL window where there is no X display (skips a failing X attempt and its warning)."""
    if not os.environ.get("DISPLAY") and "VTK_DEFAULT_OPENGL_WINDOW" not in os.environ:
        os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"


def apply_view(plotter, view: View) -> None:
    """Set a pyvista plotter's camera to ``view``."""
    camera = plotter.camera
    camera.position = view.position
    camera.focal_point = view.focal_point
    camera.up = view.view_up
    camera.view_angle = view.view_angle
    plotter.renderer.ResetCameraClippingRange()


def camera_projection(plotter) -> np.ndarray:
    """The active camera's world-to-NDC matrix for the plotter's window aspect."""
    width, height = plotter.window_size
    matrix = plotter.camera.GetCompositeProjectionTransformMatrix(width / height, -1.0, 1.0)
    return np.array([[matrix.GetElement(i, j) for j in range(4)] for i in range(4)])


def _add_layer(plotter, layer: Layer) -> None:
    if layer.mesh.n_points == 0:
        return
    common = dict(opacity=layer.opacity, show_scalar_bar=False, ambient=layer.ambient, diffuse=1.0 - layer.ambient,
                  specular=layer.specular)
    if layer.scalars is not None:
        common.update(scalars=np.asarray(layer.scalars), cmap=layer.cmap, clim=layer.clim)
    else:
        common.update(color=layer.color)
    if layer.style == "points":
        plotter.add_mesh(layer.mesh, style="points", render_points_as_spheres=True, point_size=layer.point_size, **common)
    elif layer.style == "wireframe":
        plotter.add_mesh(layer.mesh, style="wireframe", line_width=layer.line_width, lighting=False, **common)
    else:
        plotter.add_mesh(layer.mesh, smooth_shading=True, specular_power=30.0, **common)


def render(layers: Sequence[Layer], *, view: View, window_size: tuple[int, int] = (400, 300),
           background=BACKGROUND, **panel_fields) -> Panel:
    """Render layers off-screen with one headlight; return the image and its camera transform.

    The light sits at the camera, with ambient 0.2 and diffuse 0.8, so a sphere's
    centre (facing the camera) shows its colour-map colour exactly.
    """
    headless_environment()
    import pyvista

    plotter = pyvista.Plotter(off_screen=True, window_size=list(window_size), lighting="none")
    try:
        plotter.set_background(background)
        plotter.add_light(pyvista.Light(light_type="headlight"))
        for layer in layers:
            _add_layer(plotter, layer)
        apply_view(plotter, view)
        plotter.render()
        image = np.asarray(plotter.screenshot(return_img=True))[:, :, :3].copy()
        projection = camera_projection(plotter)
    finally:
        plotter.close()
    return Panel(image=image, projection=projection, view=view, **panel_fields)


# ---------------------------------------------------------------- water surface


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


# ---------------------------------------------------------------- layout


@dataclass
class FigureResult:
    """A composed figure and the panels it is made of.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    panels : list of list of Panel
        ``panels[row][column]``.
    axes : list of list of matplotlib Axes
        The image axes, same shape.
    """

    figure: object
    panels: list[list[Panel]]
    axes: list[list[object]]
    name: str = ""

    def figure_pixel(self, row: int, column: int, xy: np.ndarray) -> np.ndarray:
        """Panel pixel coordinates (column, row) to pixel coordinates of the saved PNG (at the figure's dpi)."""
        axes = self.axes[row][column]
        height = self.figure.get_size_inches()[1] * self.figure.dpi
        display = axes.transData.transform(np.asarray(xy, dtype=np.float64).reshape(-1, 2) - 0.5)
        return np.c_[display[:, 0], height - display[:, 1]]

    def save(self, path: str | os.PathLike, *, pdf: bool = False) -> list[Path]:
        """Write the figure (format from the suffix, e.g. .png or .pdf); with ``pdf`` also ``<path>.pdf``."""
        target = Path(path)
        written = [target]
        self.figure.savefig(target, dpi=self.figure.dpi)
        if pdf and target.suffix.lower() != ".pdf":
            written.append(target.with_suffix(".pdf"))
            self.figure.savefig(written[-1], dpi=self.figure.dpi)
        return written


@dataclass(frozen=True)
class Colorbar:
    """A colour bar for one row of panels."""

    clim: tuple[float, float]
    cmap: str
    label: str


def compose(panels: Sequence[Sequence[Panel]], *, row_labels: Sequence[str] = (), column_labels: Sequence[str] = (),
            colorbars: Sequence[Colorbar | None] = (), title: str = "", name: str = "", dpi: float = 100.0) -> FigureResult:
    """Lay panels out on a grid, one image pixel per figure pixel, with labels and a colour bar per row."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    rows, columns = len(panels), max(len(row) for row in panels)
    width, height = panels[0][0].size
    row_labels = [textwrap.fill(label, width=max(14, height // 9)) for label in row_labels]  # ~7 px a character, and room
    lines = max((label.count("\n") + 1 for label in row_labels), default=0)
    gap, left, right_bar = 6, (12 + 16 * lines if row_labels else 8), (84 if any(colorbars) else 8)
    fig_w = left + columns * width + (columns - 1) * gap + right_bar
    title = textwrap.fill(title, width=max(20, int(fig_w // 9)))  # bold 12 pt: ~9 px a character
    top = (24 if column_labels else 6) + (12 + 18 * (title.count("\n") + 1) if title else 0)
    fig_h = top + rows * height + (rows - 1) * gap + 6
    figure = Figure(figsize=(fig_w / dpi, fig_h / dpi), dpi=dpi)
    if title:
        figure.text(0.5, 1.0 - 8 / fig_h, title, ha="center", va="top", fontsize=12, weight="bold")
    grid_axes: list[list[object]] = []
    for r, row in enumerate(panels):
        y0 = fig_h - top - (r + 1) * height - r * gap
        row_axes = []
        for c, panel in enumerate(row):
            x0 = left + c * (width + gap)
            axes = figure.add_axes((x0 / fig_w, y0 / fig_h, width / fig_w, height / fig_h))
            axes.imshow(panel.image, interpolation="nearest", aspect="auto")
            axes.set_xticks([])
            axes.set_yticks([])
            for spine in axes.spines.values():
                spine.set_color("0.7")
            if r == 0 and c < len(column_labels):
                axes.set_title(column_labels[c], fontsize=9)
            if panel.title:
                axes.text(0.02, 0.97, panel.title, transform=axes.transAxes, ha="left", va="top", fontsize=8,
                          bbox=dict(facecolor="white", alpha=0.7, edgecolor="none", pad=1.5))
            row_axes.append(axes)
        if r < len(row_labels):
            figure.text((left - 6) / fig_w, (y0 + height / 2) / fig_h, row_labels[r], rotation=90,
                        ha="right", va="center", fontsize=10, multialignment="center")
        if r < len(colorbars) and colorbars[r] is not None:
            bar = colorbars[r]
            x_bar = left + columns * width + (columns - 1) * gap + 10
            cax = figure.add_axes((x_bar / fig_w, (y0 + 0.08 * height) / fig_h, 12 / fig_w, 0.84 * height / fig_h))
            figure.colorbar(ScalarMappable(norm=Normalize(*bar.clim), cmap=bar.cmap), cax=cax)
            cax.set_ylabel(bar.label, fontsize=8)
            cax.tick_params(labelsize=7)
        grid_axes.append(row_axes)
    return FigureResult(figure, [list(row) for row in panels], grid_axes, name)


# ---------------------------------------------------------------- helpers shared by the figures


def _spacing(fields: Mapping) -> float:
    spacing = fields.get("spacing")
    if spacing is None:
        raise PipelineError("the frame has no 'spacing' field data (not written by turbsph?)")
    return float(spacing)


def data_bounds(point_sets: Sequence[np.ndarray], *, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The box around several point sets (pad metres on each side); a unit box if all are empty."""
    nonempty = [np.asarray(p, np.float64).reshape(-1, 3) for p in point_sets if len(p)]
    if not nonempty:
        return np.zeros(3), np.ones(3)
    stacked = np.concatenate(nonempty)
    return stacked.min(axis=0) - pad, stacked.max(axis=0) + pad


def shared_range(values: Sequence[np.ndarray], *, percentile: float = 99.5) -> tuple[float, float]:
    """A colour range 0..(percentile of all values together); (0, 1) when they are all zero or empty."""
    flat = np.concatenate([np.asarray(v, np.float64).reshape(-1) for v in values]) if values else np.zeros(0)
    flat = flat[np.isfinite(flat)]
    top = float(np.percentile(flat, percentile)) if flat.size else 0.0
    if top <= 0.0:
        top = float(flat.max()) if flat.size and flat.max() > 0 else 1.0
    return 0.0, top


def default_frames(name: str, last_frame: int) -> tuple[list[int], bool]:
    """The frames figure ``name`` shows without ``--frames``: the paper's, or, where the run ends before the
    paper's last one, the paper's scaled so that its last frame is the run's (``scaled`` True).

    >>> default_frames("figure5", 150)
    ([74, 99, 125, 150], True)
    """
    paper = [int(f) for f in PAPER_FRAMES[name]]
    if last_frame >= max(paper):
        return paper, False
    scale = max(int(last_frame), 0) / max(paper)
    return sorted({int(round(f * scale)) for f in paper}), True


def _scene_name(series: Series) -> str:
    return series.source.stem if series.source is not None else "series"


def _frame_title(number: int, time: float) -> str:
    return f"frame {number}  (t = {time:.2f} s)"


def _check_frames(frames: Sequence[int]) -> list[int]:
    frames = [int(f) for f in frames]
    if not frames:
        raise PipelineError("no frames to show")
    return frames


# ---------------------------------------------------------------- Figure 5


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
    frames = _check_frames(frames)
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
            size = point_size_for(view, spacing=_spacing(fields), height=height)
            layer = points_layer(arrays["points"], scalars=arrays[name], clim=clim, cmap=cmap, point_size=size)
            row.append(render([layer], view=view, window_size=panel_size, clim=clim, cmap=cmap, label=name,
                              frame=frame_number(series, frame), time=float(fields.get("time", 0.0))))
        rows.append(row)
        bars.append(Colorbar(clim, cmap, f"|omega_{scale[0].upper()}| ({SCALE_UNITS[scale]})"))
    return compose(
        rows, row_labels=[f"{scale} scale" for scale in scales],
        column_labels=[_frame_title(p.frame, p.time) for p in rows[0]], colorbars=bars, name="figure5",
        title=f"Multi-scale vorticity magnitude seen from below, {_scene_name(series)}",
    )


# ---------------------------------------------------------------- Figure 3


def figure3(series_a: Series, series_b: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure3"],
            labels: Sequence[str] = ("conventional SPH", "our method"), bounds=None,
            panel_size: tuple[int, int] = (420, 280), cmap: str = DEFAULT_CMAP, percentile: float = 99.5,
            azimuth: float = 0.0, elevation: float = 15.0) -> FigureResult:
    """Figure 3: particles coloured by speed, two runs side by side (columns), one row per frame."""
    frames = _check_frames(frames)
    width, height = panel_size
    loaded = [[read_frame(s, f, fields=("speed",)) for s in (series_a, series_b)] for f in frames]
    box = bounds if bounds is not None else data_bounds([a["points"] for pair in loaded for a, _ in pair])
    view = view_orbit(box, azimuth=azimuth, elevation=elevation, aspect=width / height)
    rows, bars, row_labels = [], [], []
    for frame, pair in zip(frames, loaded):
        clim = shared_range([a["speed"] for a, _ in pair], percentile=percentile)
        row = []
        for series, (arrays, fields) in zip((series_a, series_b), pair):
            size = point_size_for(view, spacing=_spacing(fields), height=height)
            layer = points_layer(arrays["points"], scalars=arrays["speed"], clim=clim, cmap=cmap, point_size=size)
            row.append(render([layer], view=view, window_size=panel_size, clim=clim, cmap=cmap, label="speed",
                              frame=frame_number(series, frame), time=float(fields.get("time", 0.0))))
        rows.append(row)
        bars.append(Colorbar(clim, cmap, "speed |u| (m/s)"))
        row_labels.append(_frame_title(row[0].frame, row[0].time))
    return compose(rows, row_labels=row_labels, column_labels=list(labels), colorbars=bars, name="figure3",
                   title=f"Velocity magnitude, {_scene_name(series_a)}")


# ---------------------------------------------------------------- Figure 4


def figure4(series: Series, kernels: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure4"], bounds=None,
            panel_size: tuple[int, int] = (420, 280), cmap: str = DEFAULT_CMAP, percentile: float = 99.5,
            azimuth: float = -30.0, elevation: float = 30.0) -> FigureResult:
    """Figure 4: the SPH particles (left) and the instant kernels of the same frame (right), coloured by speed.

    The kernels of frame n were sampled from the particles at the start of the frame (frame n - 1's
    positions); their velocities are the averages at frame n's time. Kernels are drawn as spheres of
    half the Poisson-disk distance (they never overlap), over the particles as small grey points.
    """
    import pyvista

    frames = _check_frames(frames)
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
        size = point_size_for(view, spacing=_spacing(fields), height=height)
        particles = points_layer(arrays["points"], scalars=arrays["speed"], clim=clim, cmap=cmap, point_size=size)
        left = render([particles], view=view, window_size=panel_size, clim=clim, cmap=cmap, label="speed", frame=number,
                      time=time, title=f"{len(arrays['points']):,} SPH particles")
        radius = 0.5 * float(k_fields.get("kernel_min_distance", 3.0 * _spacing(fields)))
        centers = pyvista.PolyData(np.array(k_arrays["points"], dtype=np.float64).reshape(-1, 3))
        centers.point_data["speed"] = k_speed
        spheres = centers.glyph(geom=pyvista.Sphere(radius=radius, theta_resolution=16, phi_resolution=12), scale=False, orient=False) if centers.n_points else centers
        kernel_layer = Layer(spheres, np.asarray(spheres.point_data["speed"]) if spheres.n_points else None, clim, cmap, style="surface", specular=0.2)
        grey = points_layer(arrays["points"], color=(0.55, 0.55, 0.55), point_size=max(2.0, 0.4 * size))
        right = render([grey, kernel_layer], view=view, window_size=panel_size, clim=clim, cmap=cmap, label="speed",
                       frame=number, time=time, title=f"{len(k_speed):,} instant kernels (h_L = {float(k_fields.get('kernel_radius', 0.0)):.3g} m)")
        rows.append([left, right])
        bars.append(Colorbar(clim, cmap, "speed (m/s)"))
        row_labels.append(_frame_title(number, time))
    return compose(rows, row_labels=row_labels, column_labels=["SPH particles", "instant kernels (large scale)"],
                   colorbars=bars, name="figure4", title=f"Instant kernels generated at the fluid volumes, {_scene_name(series)}")


# ---------------------------------------------------------------- Figures 7 and 8 (water surface)


def surface_layers(arrays: Mapping[str, np.ndarray], fields: Mapping, *, domain=None, obstacles: Sequence = (),
                   emitters: Sequence[Mapping] = (), color=WATER) -> list[Layer]:
    """The water surface of a frame, with the domain floor and outline, obstacles and emitters."""
    import pyvista

    spacing = _spacing(fields)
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
        direction = _unit(emitter["direction"])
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
    frames = _check_frames(frames)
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
    column_labels = [_frame_title(p.frame, p.time) for p in rows[0][:-1]] + [f"frame {rows[0][-1].frame} (magnified)"]
    return compose(rows, row_labels=list(labels), column_labels=column_labels, name="figure7",
                   title=f"Water surface, {_scene_name(series_a)}")


DEFAULT_FIGURE8_ANGLES = ((-35.0, 28.0), (35.0, 50.0), (-75.0, 18.0))


def figure8(series_a: Series, series_b: Series, *, frames: Sequence[int] = PAPER_FRAMES["figure8"],
            labels: Sequence[str] = ("conventional SPH", "our method"), domain=None, obstacles: Sequence = (),
            emitters: Sequence[Mapping] = (), angles: Sequence[tuple[float, float]] = DEFAULT_FIGURE8_ANGLES,
            panel_size: tuple[int, int] = (360, 240)) -> FigureResult:
    """Figure 8: the water surface of two runs (rows), one camera angle (azimuth, elevation) per column."""
    frames = _check_frames(frames)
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
    column_labels = [f"{_frame_title(p.frame, p.time)}, view {i + 1}" for i, p in enumerate(rows[0])]
    return compose(rows, row_labels=list(labels), column_labels=column_labels, name="figure8",
                   title=f"Water surface from three camera angles, {_scene_name(series_a)}")


# ---------------------------------------------------------------- run preview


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
