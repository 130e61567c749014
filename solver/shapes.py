"""The :class:`Shape` interface, :class:`GeometryError`, input checks and the analytic shapes.

:class:`Box`, :class:`Sphere` and :class:`Cylinder` are solid obstacles; the lattice and
box-mesh helpers here also serve :class:`turbsph.solver.walls.DomainWalls`. Use them through
:mod:`turbsph.solver.geometry`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

from .point_sets import thin_mask

Vec3 = tuple[float, float, float]
ArrayLike3 = Union[Sequence[float], np.ndarray]

__all__ = ["GeometryError", "Shape", "Box", "Sphere", "Cylinder", "Vec3", "ArrayLike3"]


class GeometryError(ValueError):
    """Invalid geometry input (bad dimensions, unreadable or open mesh, ...)."""


# ---------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------


def vec3(value: ArrayLike3, name: str) -> Vec3:
    """A 3-vector as a tuple of floats; GeometryError unless 3 finite numbers."""
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise GeometryError(f"{name} must be 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def positive(value: float, name: str) -> float:
    """A strictly positive finite scalar as float; GeometryError otherwise."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise GeometryError(f"{name} must be a positive finite number, got {value!r}")
    return v


def box_corners(lo: ArrayLike3, hi: ArrayLike3, owner: str) -> tuple[Vec3, Vec3]:
    """``(lo, hi)`` of a box as float tuples; GeometryError unless ``hi > lo`` on every axis."""
    lo_t = vec3(lo, f"{owner}.lo")
    hi_t = vec3(hi, f"{owner}.hi")
    if not all(h > l for l, h in zip(lo_t, hi_t)):
        raise GeometryError(f"{owner}: hi {hi_t} must exceed lo {lo_t} on every axis")
    return lo_t, hi_t


def as_points(points: ArrayLike3) -> np.ndarray:
    """``points`` as a float64 ``(n, 3)`` array (one 3-vector gives ``n = 1``)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[1] != 3:
        raise GeometryError(f"points must have shape (n, 3), got {np.shape(points)}")
    return p


def empty_points() -> np.ndarray:
    """A float64 ``(0, 3)`` array."""
    return np.zeros((0, 3), dtype=np.float64)


def clamp_margin(margin: float) -> float:
    """The ``margin`` of ``contains`` as a float, negative values meaning 0."""
    return max(float(margin), 0.0)


# ---------------------------------------------------------------------------
# sampling and meshing helpers
# ---------------------------------------------------------------------------


def spaced(points: np.ndarray, spacing: float) -> np.ndarray:
    """``points`` less those within half a spacing of an earlier kept one (every sampler's rule)."""
    return points[thin_mask(points, 0.5 * spacing)]


def axis_count(length: float, spacing: float) -> int:
    """Number of intervals for a closed segment sampled at ~spacing."""
    return max(1, int(round(length / spacing)))


def segment_nodes(start: float, stop: float, spacing: float) -> np.ndarray:
    """``start .. stop`` in :func:`axis_count` equal intervals, both ends included."""
    return np.linspace(start, stop, axis_count(stop - start, spacing) + 1)


def grid_surface(coords: list[np.ndarray], faces: list[tuple[int, int]]) -> np.ndarray:
    """Points of the lattice ``coords[0] x coords[1] x coords[2]`` lying on listed faces.

    ``faces`` holds ``(axis, side)`` with side 0 = first coordinate, 1 = last.
    Edge and corner points shared by several faces appear once.
    """
    n = [len(c) for c in coords]
    blocks = []
    for axis, side in faces:
        o1, o2 = [a for a in range(3) if a != axis]
        i1, i2 = np.meshgrid(np.arange(n[o1]), np.arange(n[o2]), indexing="ij")
        idx = np.empty((i1.size, 3), dtype=np.int64)
        idx[:, axis] = 0 if side == 0 else n[axis] - 1
        idx[:, o1] = i1.reshape(-1)
        idx[:, o2] = i2.reshape(-1)
        blocks.append(idx)
    if not blocks:
        return empty_points()
    idx = np.unique(np.concatenate(blocks), axis=0)
    return np.stack([coords[a][idx[:, a]] for a in range(3)], axis=1)


def box_mesh(lo: np.ndarray, hi: np.ndarray, faces: list[tuple[int, int]] | None = None):
    """8-vertex box triangulation, outward normals, optionally only some ``(axis, side)`` faces."""
    corners = np.array(
        [[(hi if (c >> a) & 1 else lo)[a] for a in range(3)] for c in range(8)],
        dtype=np.float64,
    )
    # corner index bit a set -> hi along axis a
    quads = {
        (0, 0): (0, 4, 6, 2),
        (0, 1): (1, 3, 7, 5),
        (1, 0): (0, 1, 5, 4),
        (1, 1): (2, 6, 7, 3),
        (2, 0): (0, 2, 3, 1),
        (2, 1): (4, 5, 7, 6),
    }
    keys = list(quads) if faces is None else faces
    tris = []
    for k in keys:
        a, b, c, d = quads[k]
        tris += [(a, b, c), (a, c, d)]
    return corners, np.array(tris, dtype=np.int64).reshape(-1, 3)


# ---------------------------------------------------------------------------
# shape interface
# ---------------------------------------------------------------------------


class Shape(ABC):
    """Common interface of all shapes."""

    @abstractmethod
    def sample_surface(self, spacing: float) -> np.ndarray:
        """Boundary particles on the surface, ``(m, 3)`` float64."""

    @abstractmethod
    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Boolean mask ``(n,)``: inside, or within ``margin`` of the surface."""

    @abstractmethod
    def surface_mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Triangulated surface ``(points (k, 3) float64, triangles (t, 3) int64)``."""

    @abstractmethod
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lo, hi)``."""


# ---------------------------------------------------------------------------
# analytic shapes
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Box(Shape):
    """Solid axis-aligned box obstacle ``[lo, hi]`` (``hi > lo`` componentwise); its surface is the 6 faces."""

    lo: Vec3
    hi: Vec3

    def __post_init__(self) -> None:
        lo, hi = box_corners(self.lo, self.hi, "Box")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Grid points on the 6 faces (edges and corners included).

        Each axis of length ``L`` is split into ``max(1, round(L / spacing))``
        equal intervals.
        """
        s = positive(spacing, "spacing")
        lo, hi = np.array(self.lo), np.array(self.hi)
        coords = [segment_nodes(lo[a], hi[a], s) for a in range(3)]
        return spaced(grid_surface(coords, [(a, side) for a in range(3) for side in (0, 1)]), s)

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points inside the box or within euclidean distance ``margin`` of it."""
        p = as_points(points)
        lo, hi = np.array(self.lo), np.array(self.hi)
        d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return np.einsum("ij,ij->i", d, d) <= clamp_margin(margin) ** 2

    def surface_mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """12-triangle mesh of the box (``resolution`` unused)."""
        return box_mesh(np.array(self.lo), np.array(self.hi))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.lo), np.array(self.hi)


@dataclass(frozen=True)
class Sphere(Shape):
    """Solid sphere of positive ``radius`` about ``center``."""

    center: Vec3
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", vec3(self.center, "Sphere.center"))
        object.__setattr__(self, "radius", positive(self.radius, "Sphere.radius"))

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Fibonacci lattice with ``round(4 pi r^2 / spacing^2)`` points."""
        s = positive(spacing, "spacing")
        r = self.radius
        n = max(1, int(round(4.0 * math.pi * r * r / (s * s))))
        i = np.arange(n, dtype=np.float64)
        z = 1.0 - (2.0 * i + 1.0) / n
        rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
        phi = i * (math.pi * (3.0 - math.sqrt(5.0)))
        unit = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
        unit /= np.linalg.norm(unit, axis=1, keepdims=True)
        return spaced(np.array(self.center) + r * unit, s)

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points with ``|p - center| <= radius + margin``."""
        p = as_points(points) - np.array(self.center)
        rr = self.radius + clamp_margin(margin)
        return np.einsum("ij,ij->i", p, p) <= rr * rr

    def surface_mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """UV sphere with ``resolution`` segments around and ``resolution // 2`` rings."""
        n_lon = max(3, int(resolution))
        n_lat = max(2, int(resolution) // 2)
        theta = np.linspace(0.0, math.pi, n_lat + 1)[1:-1]
        phi = np.arange(n_lon) * (2.0 * math.pi / n_lon)
        st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
        ring = np.stack(
            [st * np.cos(phi)[None, :], st * np.sin(phi)[None, :], ct * np.ones((1, n_lon))],
            axis=-1,
        ).reshape(-1, 3)
        unit = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]])
        pts = np.array(self.center) + self.radius * unit
        south = len(unit) - 1
        tris = []
        j = np.arange(n_lon)
        jn = (j + 1) % n_lon
        first = 1 + j
        tris.append(np.stack([np.zeros(n_lon, np.int64), first, 1 + jn], axis=1))
        for k in range(n_lat - 2):
            a = 1 + k * n_lon + j
            b = 1 + k * n_lon + jn
            c = 1 + (k + 1) * n_lon + j
            d = 1 + (k + 1) * n_lon + jn
            tris.append(np.stack([a, c, d], axis=1))
            tris.append(np.stack([a, d, b], axis=1))
        last = 1 + (n_lat - 2) * n_lon
        tris.append(np.stack([np.full(n_lon, south), last + jn, last + j], axis=1))
        return pts, np.concatenate(tris).astype(np.int64)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.array(self.center)
        return c - self.radius, c + self.radius


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors ``u, v`` with ``(u, v, axis)`` right-handed orthonormal."""
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    return u, v


def _ring_count(radius: float, spacing: float) -> int:
    """Points on a circle of ``radius`` sampled at ~spacing (at least 3)."""
    return max(3, int(round(2.0 * math.pi * radius / spacing)))


@dataclass(frozen=True)
class Cylinder(Shape):
    """Solid finite cylinder (a pole).

    ``base_center`` is the centre of the base disc, ``axis`` a vector (normalized here) or
    ``'x' | 'y' | 'z'``, ``height`` the length along it; ``capped`` samples (and meshes) the
    end discs too.
    """

    base_center: Vec3
    axis: Union[Vec3, str]
    radius: float
    height: float
    capped: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "base_center", vec3(self.base_center, "Cylinder.base_center"))
        ax = self.axis
        if isinstance(ax, str):
            if ax.lower() not in ("x", "y", "z"):
                raise GeometryError(f"Cylinder.axis must be 'x', 'y', 'z' or a vector, got {ax!r}")
            vec = np.eye(3)["xyz".index(ax.lower())]
        else:
            vec = np.array(vec3(ax, "Cylinder.axis"))
            norm = float(np.linalg.norm(vec))
            if norm == 0.0:
                raise GeometryError("Cylinder.axis must be non-zero")
            vec = vec / norm
        object.__setattr__(self, "axis", (float(vec[0]), float(vec[1]), float(vec[2])))
        object.__setattr__(self, "radius", positive(self.radius, "Cylinder.radius"))
        object.__setattr__(self, "height", positive(self.height, "Cylinder.height"))
        object.__setattr__(self, "capped", bool(self.capped))

    def _local(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axial coordinate ``t`` and radial distance ``rho`` of points."""
        d = p - np.array(self.base_center)
        t = d @ np.array(self.axis)
        radial = d - t[:, None] * np.array(self.axis)
        return t, np.linalg.norm(radial, axis=1)

    def _to_world(self, t: np.ndarray, rho: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Points at axial ``t``, radius ``rho`` and angle ``phi``."""
        a = np.array(self.axis)
        u, v = _frame(a)
        return (
            np.array(self.base_center)
            + t[:, None] * a
            + (rho * np.cos(phi))[:, None] * u
            + (rho * np.sin(phi))[:, None] * v
        )

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Rings on the side (rims included) plus concentric rings on the caps."""
        s = positive(spacing, "spacing")
        r, h = self.radius, self.height
        n_phi = _ring_count(r, s)
        phi = np.arange(n_phi) * (2.0 * math.pi / n_phi)
        tt, pp = np.meshgrid(segment_nodes(0.0, h, s), phi, indexing="ij")
        t_all = [tt.reshape(-1)]
        rho_all = [np.full(tt.size, r)]
        phi_all = [pp.reshape(-1)]
        if self.capped:
            n_r = axis_count(r, s)
            for k in range(n_r):  # rim ring (k = n_r) comes from the side
                rho_k = r * k / n_r
                m = 1 if k == 0 else _ring_count(rho_k, s)
                ph = (np.arange(m) + 0.5 * (k % 2)) * (2.0 * math.pi / m)
                for t_cap in (0.0, h):
                    t_all.append(np.full(m, t_cap))
                    rho_all.append(np.full(m, rho_k))
                    phi_all.append(ph)
        pts = self._to_world(np.concatenate(t_all), np.concatenate(rho_all), np.concatenate(phi_all))
        return spaced(pts, s)

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points inside the finite solid cylinder or within ``margin`` of it."""
        t, rho = self._local(as_points(points))
        dr = np.maximum(rho - self.radius, 0.0)
        dt = np.maximum(np.maximum(-t, t - self.height), 0.0)
        return dr * dr + dt * dt <= clamp_margin(margin) ** 2

    def surface_mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Side with ``resolution`` facets, plus fan caps when ``capped``."""
        n = max(3, int(resolution))
        phi = np.arange(n) * (2.0 * math.pi / n)
        ring_t = np.concatenate([np.zeros(n), np.full(n, self.height)])
        pts = self._to_world(ring_t, np.full(2 * n, self.radius), np.concatenate([phi, phi]))
        j = np.arange(n)
        jn = (j + 1) % n
        tris = [np.stack([j, jn, n + jn], axis=1), np.stack([j, n + jn, n + j], axis=1)]
        if self.capped:
            centers = self._to_world(np.array([0.0, self.height]), np.zeros(2), np.zeros(2))
            pts = np.vstack([pts, centers])
            cb, ct = 2 * n, 2 * n + 1
            tris.append(np.stack([np.full(n, cb), jn, j], axis=1))
            tris.append(np.stack([np.full(n, ct), n + j, n + jn], axis=1))
        return pts, np.concatenate(tris).astype(np.int64)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        a = np.array(self.axis)
        ext = self.radius * np.sqrt(np.clip(1.0 - a * a, 0.0, None))
        ends = np.array([self.base_center, np.array(self.base_center) + self.height * a])
        return ends.min(axis=0) - ext, ends.max(axis=0) + ext
