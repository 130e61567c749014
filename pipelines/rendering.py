"""Headless rendering for the figures: cameras that frame a box, layers to draw, panels with their camera transform.

:func:`render` draws layers off-screen with pyvista and returns a :class:`Panel`: the image and the
world-to-NDC matrix that made it, so a caller (or a test) can project any particle to its pixel.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np

DEFAULT_CMAP = "jet"  # the paper: blue low, red high ("turbo" is the perceptually smoother option)
BACKGROUND = (1.0, 1.0, 1.0)
WATER = (0.30, 0.55, 0.85)
OBSTACLE = (0.93, 0.93, 0.93)
EMITTER = (0.10, 0.25, 0.85)
FLOOR = (0.80, 0.80, 0.78)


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


def unit(v) -> np.ndarray:
    """``v`` scaled to length 1 (float64)."""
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
    forward = unit(direction)
    up = unit(np.asarray(view_up, np.float64) - np.dot(view_up, forward) * forward)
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
