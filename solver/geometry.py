"""Boundary sampling and shape tests for Akinci et al. (2012) boundary particles.

Pure numpy (plus meshio for reading mesh files). All lengths are SI metres,
every returned coordinate array is float64 with shape ``(n, 3)``. The ``y``
axis is up (gravity along ``-y``).

Every shape has the same interface (see :class:`Shape`):

* ``sample_surface(spacing)`` -- boundary particles on the surface, roughly
  one per ``spacing**2`` of area, nearest-neighbour distances close to
  ``spacing``, no two closer than ``0.5 * spacing``, edges and corners
  included.
* ``contains(points, margin=0.0)`` -- boolean mask of points inside the
  solid, or within ``margin`` of it from outside when ``margin > 0``.
* ``surface_mesh(resolution)`` -- ``(points, triangles)`` for visualization.
* ``bounds()`` -- axis-aligned bounding box ``(lo, hi)``.

Helpers: :func:`fill_box` (regular fluid lattice; :func:`box_lattice_shape` its size), :func:`remove_overlaps`
(drop fluid particles too close to boundary particles).
"""

from __future__ import annotations

import math
import os
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Sequence, Union

import numpy as np

Vec3 = tuple[float, float, float]
ArrayLike3 = Union[Sequence[float], np.ndarray]

__all__ = [
    "GeometryError",
    "Shape",
    "Box",
    "Sphere",
    "Cylinder",
    "TriangleMesh",
    "DomainWalls",
    "box_lattice_shape",
    "fill_box",
    "remove_overlaps",
    "dedupe_points",
]

_AXES = {"x": 0, "y": 1, "z": 2}


class GeometryError(ValueError):
    """Invalid geometry input (bad dimensions, unreadable or open mesh, ...)."""


# ---------------------------------------------------------------------------
# small validation helpers
# ---------------------------------------------------------------------------


def _vec3(value: ArrayLike3, name: str) -> Vec3:
    """Convert a 3-vector to a tuple of floats, validating shape and finiteness."""
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise GeometryError(f"{name} must be 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _positive(value: float, name: str) -> float:
    """Validate a strictly positive finite scalar."""
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise GeometryError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _as_points(points: ArrayLike3) -> np.ndarray:
    """Return ``points`` as a float64 ``(n, 3)`` array."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[1] != 3:
        raise GeometryError(f"points must have shape (n, 3), got {np.shape(points)}")
    return p


def _empty_points() -> np.ndarray:
    return np.zeros((0, 3), dtype=np.float64)


# ---------------------------------------------------------------------------
# cell hash neighbour search (O(n))
# ---------------------------------------------------------------------------

_OFFSETS = np.array(
    [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)],
    dtype=np.int64,
)


def _pairs_within(
    a: np.ndarray, b: np.ndarray, radius: float, chunk: int = 200_000
) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs ``(i, j)`` with ``|a[i] - b[j]| < radius``.

    Parameters
    ----------
    a, b : (na, 3), (nb, 3) arrays
    radius : search radius (also the hash cell size)
    chunk : number of query points of ``a`` processed at once

    Returns
    -------
    ia, ib : int64 index arrays of equal length (each pair once).
    """
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if len(a) == 0 or len(b) == 0:
        return empty
    origin = np.minimum(a.min(axis=0), b.min(axis=0))
    ca = np.floor((a - origin) / radius).astype(np.int64) + 1
    cb = np.floor((b - origin) / radius).astype(np.int64) + 1
    dims = np.maximum(ca.max(axis=0), cb.max(axis=0)) + 2
    exact = float(dims[0]) * float(dims[1]) * float(dims[2]) < 2.0**62

    def key(c: np.ndarray) -> np.ndarray:
        if exact:
            return (c[:, 0] * dims[1] + c[:, 1]) * dims[2] + c[:, 2]
        # hashed keys may collide: collisions only add candidates that the
        # distance test rejects, or duplicate pairs removed below
        with np.errstate(over="ignore"):
            return (c[:, 0] * 73856093) ^ (c[:, 1] * 19349663) ^ (c[:, 2] * 83492791)

    kb = key(cb)
    order = np.argsort(kb, kind="stable")
    kb_sorted = kb[order]
    r2 = radius * radius
    out_a: list[np.ndarray] = []
    out_b: list[np.ndarray] = []
    for s in range(0, len(a), chunk):
        ca_c = ca[s : s + chunk]
        a_c = a[s : s + chunk]
        idx_c = np.arange(s, s + len(ca_c), dtype=np.int64)
        for off in _OFFSETS:
            ka = key(ca_c + off)
            start = np.searchsorted(kb_sorted, ka, side="left")
            end = np.searchsorted(kb_sorted, ka, side="right")
            cnt = end - start
            total = int(cnt.sum())
            if total == 0:
                continue
            rep = np.repeat(np.arange(len(ka)), cnt)
            pos = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt) + start[rep]
            jb = order[pos]
            d = a_c[rep] - b[jb]
            m = np.einsum("ij,ij->i", d, d) < r2
            out_a.append(idx_c[rep[m]])
            out_b.append(jb[m])
    if not out_a:
        return empty
    ia = np.concatenate(out_a)
    ib = np.concatenate(out_b)
    if not exact and len(ia):
        pairs = np.unique(np.stack([ia, ib], axis=1), axis=0)
        ia, ib = pairs[:, 0], pairs[:, 1]
    return ia, ib


def _thin_mask(points: np.ndarray, radius: float, rank: np.ndarray | None = None) -> np.ndarray:
    """Greedy thinning: keep-mask such that no two kept points are closer than ``radius``.

    Equivalent to visiting points in increasing ``rank`` and keeping a point
    when no already kept point lies within ``radius`` (lexicographically first
    maximal independent set), computed with vectorized rounds.
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=bool)
    if rank is None:
        rank = np.arange(n)
    i, j = _pairs_within(points, points, radius)
    sel = rank[i] < rank[j]
    i, j = i[sel], j[sel]  # i has priority over j
    status = np.zeros(n, dtype=np.int8)  # 0 undecided, 1 kept, 2 dropped
    while True:
        und = status == 0
        if not und.any():
            break
        hit = np.zeros(n, dtype=bool)
        hit[j[status[i] == 1]] = True
        hit[i[status[j] == 1]] = True
        status[und & hit] = 2
        und = status == 0
        blocked = np.zeros(n, dtype=bool)
        blocked[j[und[i] & und[j]]] = True
        status[und & ~blocked] = 1
        live = (status[i] == 0) | (status[j] == 0)
        i, j = i[live], j[live]
    return status == 1


def dedupe_points(points: ArrayLike3, min_distance: float) -> np.ndarray:
    """Remove near-duplicates so that no two points are closer than ``min_distance``.

    Points are visited in input order; a point is dropped when an earlier kept
    point lies closer than ``min_distance``. Uses a cell hash (O(n)).

    Parameters
    ----------
    points : (n, 3) array
    min_distance : positive distance

    Returns
    -------
    (m, 3) float64 array, a subset of ``points`` in input order.
    """
    p = _as_points(points)
    r = _positive(min_distance, "min_distance")
    return p[_thin_mask(p, r)]


def remove_overlaps(
    fluid_points: ArrayLike3, boundary_points: ArrayLike3, min_distance: float
) -> tuple[np.ndarray, int]:
    """Drop fluid points closer than ``min_distance`` to any boundary point.

    Parameters
    ----------
    fluid_points : (n, 3) array
    boundary_points : (m, 3) array
    min_distance : positive distance; a fluid point is removed when
        ``|x_fluid - x_boundary| < min_distance`` for some boundary point.

    Returns
    -------
    kept_points : (k, 3) float64 array (input order preserved)
    removed_count : ``n - k``
    """
    f = _as_points(fluid_points)
    b = _as_points(boundary_points)
    r = _positive(min_distance, "min_distance")
    ia, _ = _pairs_within(f, b, r)
    bad = np.zeros(len(f), dtype=bool)
    bad[ia] = True
    return f[~bad].copy(), int(bad.sum())


def box_lattice_shape(lo: ArrayLike3, hi: ArrayLike3, spacing: float) -> tuple[int, int, int]:
    """Particles per axis :func:`fill_box` puts in ``[lo, hi]``: floor(W / spacing), whole cells only."""
    lo_v = np.array(_vec3(lo, "lo"))
    hi_v = np.array(_vec3(hi, "hi"))
    s = _positive(spacing, "spacing")
    ext = hi_v - lo_v
    if np.any(ext < 0):
        raise GeometryError(f"fill_box: hi {tuple(hi_v)} below lo {tuple(lo_v)}")
    n = np.maximum(np.floor(ext / s + 1e-6), 0).astype(np.int64)
    return int(n[0]), int(n[1]), int(n[2])


def fill_box(lo: ArrayLike3, hi: ArrayLike3, spacing: float) -> np.ndarray:
    """Regular lattice ``lo + spacing * (i + 0.5)`` whose spacing-sized cells lie inside ``[lo, hi]``.

    A block of width ``W`` gets ``floor(W / spacing)`` particles per axis (``W / spacing``
    for a multiple): every particle owns a whole cell of the block, so a block that
    spans the tank keeps the rest distance to the walls' boundary particles even when
    its width is not a multiple of the spacing (a partly filled last cell would put
    fluid within 0.6 spacings of the wall and start the run with a 20 % over-density).

    Returns
    -------
    (n, 3) float64 array, x index slowest, z index fastest.
    """
    n = box_lattice_shape(lo, hi, spacing)
    lo_v, s = np.array(_vec3(lo, "lo")), float(spacing)
    axes = [lo_v[a] + s * (np.arange(n[a]) + 0.5) for a in range(3)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.reshape(-1) for g in grid], axis=1).astype(np.float64)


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


def _grid_surface(
    coords: list[np.ndarray], faces: list[tuple[int, int]]
) -> np.ndarray:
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
        return _empty_points()
    idx = np.unique(np.concatenate(blocks), axis=0)
    return np.stack([coords[a][idx[:, a]] for a in range(3)], axis=1)


def _box_mesh(lo: np.ndarray, hi: np.ndarray, faces: list[tuple[int, int]] | None = None):
    """8-vertex box triangulation, outward normals, optionally only some faces."""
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


def _axis_count(length: float, spacing: float) -> int:
    """Number of intervals for a closed segment sampled at ~spacing."""
    return max(1, int(round(length / spacing)))


# ---------------------------------------------------------------------------
# analytic shapes
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Box(Shape):
    """Solid axis-aligned box obstacle ``[lo, hi]``; its surface is the 6 faces.

    Parameters
    ----------
    lo, hi : opposite corners, ``hi > lo`` componentwise.
    """

    lo: Vec3
    hi: Vec3

    def __post_init__(self) -> None:
        lo = _vec3(self.lo, "Box.lo")
        hi = _vec3(self.hi, "Box.hi")
        if not all(h > l for l, h in zip(lo, hi)):
            raise GeometryError(f"Box: hi {hi} must exceed lo {lo} on every axis")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Grid points on the 6 faces (edges and corners included).

        Each axis of length ``L`` is split into ``max(1, round(L / spacing))``
        equal intervals.
        """
        s = _positive(spacing, "spacing")
        lo, hi = np.array(self.lo), np.array(self.hi)
        coords = [np.linspace(lo[a], hi[a], _axis_count(hi[a] - lo[a], s) + 1) for a in range(3)]
        pts = _grid_surface(coords, [(a, side) for a in range(3) for side in (0, 1)])
        return pts[_thin_mask(pts, 0.5 * s)]

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points inside the box or within euclidean distance ``margin`` of it."""
        p = _as_points(points)
        lo, hi = np.array(self.lo), np.array(self.hi)
        d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return np.einsum("ij,ij->i", d, d) <= max(float(margin), 0.0) ** 2

    def surface_mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """12-triangle mesh of the box (``resolution`` unused)."""
        return _box_mesh(np.array(self.lo), np.array(self.hi))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.lo), np.array(self.hi)


@dataclass(frozen=True)
class Sphere(Shape):
    """Solid sphere.

    Parameters
    ----------
    center : centre point
    radius : positive radius
    """

    center: Vec3
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "Sphere.center"))
        object.__setattr__(self, "radius", _positive(self.radius, "Sphere.radius"))

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Fibonacci lattice with ``round(4 pi r^2 / spacing^2)`` points."""
        s = _positive(spacing, "spacing")
        r = self.radius
        n = max(1, int(round(4.0 * math.pi * r * r / (s * s))))
        i = np.arange(n, dtype=np.float64)
        z = 1.0 - (2.0 * i + 1.0) / n
        rho = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
        phi = i * (math.pi * (3.0 - math.sqrt(5.0)))
        unit = np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)
        unit /= np.linalg.norm(unit, axis=1, keepdims=True)
        pts = np.array(self.center) + r * unit
        return pts[_thin_mask(pts, 0.5 * s)]

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points with ``|p - center| <= radius + margin``."""
        p = _as_points(points) - np.array(self.center)
        rr = self.radius + max(float(margin), 0.0)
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


@dataclass(frozen=True)
class Cylinder(Shape):
    """Solid finite cylinder (a pole).

    Parameters
    ----------
    base_center : centre of the base disc
    axis : unit vector (normalized here) or axis letter ``'x' | 'y' | 'z'``
    radius : positive radius
    height : positive length along ``axis`` from ``base_center``
    capped : sample (and mesh) the end discs too
    """

    base_center: Vec3
    axis: Union[Vec3, str]
    radius: float
    height: float
    capped: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "base_center", _vec3(self.base_center, "Cylinder.base_center"))
        ax = self.axis
        if isinstance(ax, str):
            if ax.lower() not in _AXES:
                raise GeometryError(f"Cylinder.axis must be 'x', 'y', 'z' or a vector, got {ax!r}")
            vec = np.eye(3)[_AXES[ax.lower()]]
        else:
            vec = np.array(_vec3(ax, "Cylinder.axis"))
            norm = float(np.linalg.norm(vec))
            if norm == 0.0:
                raise GeometryError("Cylinder.axis must be non-zero")
            vec = vec / norm
        object.__setattr__(self, "axis", (float(vec[0]), float(vec[1]), float(vec[2])))
        object.__setattr__(self, "radius", _positive(self.radius, "Cylinder.radius"))
        object.__setattr__(self, "height", _positive(self.height, "Cylinder.height"))
        object.__setattr__(self, "capped", bool(self.capped))

    def _local(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axial coordinate ``t`` and radial distance ``rho`` of points."""
        d = p - np.array(self.base_center)
        t = d @ np.array(self.axis)
        radial = d - t[:, None] * np.array(self.axis)
        return t, np.linalg.norm(radial, axis=1)

    def _to_world(self, t: np.ndarray, rho: np.ndarray, phi: np.ndarray) -> np.ndarray:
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
        s = _positive(spacing, "spacing")
        r, h = self.radius, self.height
        n_phi = max(3, int(round(2.0 * math.pi * r / s)))
        n_h = _axis_count(h, s)
        phi = np.arange(n_phi) * (2.0 * math.pi / n_phi)
        tt, pp = np.meshgrid(np.linspace(0.0, h, n_h + 1), phi, indexing="ij")
        t_all = [tt.reshape(-1)]
        rho_all = [np.full(tt.size, r)]
        phi_all = [pp.reshape(-1)]
        if self.capped:
            n_r = _axis_count(r, s)
            for k in range(n_r):  # rim ring (k = n_r) comes from the side
                rho_k = r * k / n_r
                m = 1 if k == 0 else max(3, int(round(2.0 * math.pi * rho_k / s)))
                ph = (np.arange(m) + 0.5 * (k % 2)) * (2.0 * math.pi / m)
                for t_cap in (0.0, h):
                    t_all.append(np.full(m, t_cap))
                    rho_all.append(np.full(m, rho_k))
                    phi_all.append(ph)
        pts = self._to_world(np.concatenate(t_all), np.concatenate(rho_all), np.concatenate(phi_all))
        return pts[_thin_mask(pts, 0.5 * s)]

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points inside the finite solid cylinder or within ``margin`` of it."""
        t, rho = self._local(_as_points(points))
        dr = np.maximum(rho - self.radius, 0.0)
        dt = np.maximum(np.maximum(-t, t - self.height), 0.0)
        return dr * dr + dt * dt <= max(float(margin), 0.0) ** 2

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


# ---------------------------------------------------------------------------
# triangle meshes
# ---------------------------------------------------------------------------


def _weld(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tol``; return ``(unique_points, inverse)``."""
    n = len(points)
    label = np.arange(n)
    if n and tol > 0.0:
        i, j = _pairs_within(points, points, tol)
        sel = i < j
        i, j = i[sel], j[sel]
        while len(i):
            new = label.copy()
            np.minimum.at(new, j, label[i])
            np.minimum.at(new, i, label[j])
            new = new[new]
            if np.array_equal(new, label):
                break
            label = new
    uniq, inverse = np.unique(label, return_inverse=True)
    return points[uniq], inverse.reshape(-1)


def _triangles_from_cells(cells) -> np.ndarray:
    """Triangles from meshio cell blocks (quads and polygons fan-split)."""
    tris = []
    for block in cells:
        data = np.asarray(block.data, dtype=np.int64)
        if data.ndim != 2 or data.shape[1] < 3:
            continue
        if block.type not in ("triangle", "quad") and not block.type.startswith("polygon"):
            continue
        for k in range(1, data.shape[1] - 1):
            tris.append(data[:, [0, k, k + 1]])
    if not tris:
        return np.zeros((0, 3), dtype=np.int64)
    return np.concatenate(tris)


def _signed_volume(v: np.ndarray, t: np.ndarray) -> float:
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _clean_mesh(vertices: np.ndarray, triangles: np.ndarray, prefix: str) -> tuple[np.ndarray, np.ndarray]:
    """Weld, drop degenerate triangles, check closedness/orientation, orient outward."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles)
    if v.ndim != 2 or v.shape[1] not in (2, 3):
        raise GeometryError(f"{prefix}vertices must have shape (n, 3), got {v.shape}")
    if v.shape[1] == 2:
        v = np.column_stack([v, np.zeros(len(v))])
    if t.size == 0:
        raise GeometryError(f"{prefix}mesh contains no triangles")
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise GeometryError(f"{prefix}triangles must be an integer array of shape (t, 3)")
    t = t.astype(np.int64)
    if t.min() < 0 or t.max() >= len(v):
        raise GeometryError(f"{prefix}triangle vertex index out of range")
    if not np.all(np.isfinite(v)):
        raise GeometryError(f"{prefix}vertex coordinates must be finite")
    used = np.unique(t)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    v, t = v[used], remap[t]
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    v, inverse = _weld(v, 1e-9 * diag if diag > 0 else 0.0)
    t = inverse[t]
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])]
    if len(t) == 0:
        raise GeometryError(f"{prefix}mesh contains no triangles (all degenerate)")
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, counts = np.unique(undirected, axis=0, return_counts=True)
    n_open = int((counts == 1).sum())
    n_multi = int((counts > 2).sum())
    if n_open or n_multi:
        parts = []
        if n_open:
            parts.append(f"{n_open} open edges (used by only one triangle)")
        if n_multi:
            parts.append(f"{n_multi} non-manifold edges (shared by more than two triangles)")
        raise GeometryError(
            f"{prefix}mesh is not closed: {', '.join(parts)}; "
            "every edge must be shared by exactly two triangles"
        )
    _, dcounts = np.unique(directed, axis=0, return_counts=True)
    n_bad = int((dcounts > 1).sum())
    if n_bad:
        raise GeometryError(
            f"{prefix}triangles are not consistently oriented "
            f"({n_bad} edges traversed twice in the same direction)"
        )
    vol = _signed_volume(v - v.mean(axis=0), t)
    if not abs(vol) > 1e-12 * max(diag, 1e-300) ** 3:
        raise GeometryError(f"{prefix}mesh encloses no volume")
    if vol < 0:
        t = t[:, ::-1].copy()
    return v, t


def _face_candidates(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, step: float, rng: np.random.Generator
) -> np.ndarray:
    """Stratified random points inside triangles, about one per ``step**2`` of area.

    Each triangle gets a grid of cells (sides ``<= step``) in its own plane,
    aligned with its longest edge; one uniform random point per cell is kept
    when it falls inside the triangle. Independent of the triangle shape.
    """
    tri = np.stack([a, b, c], axis=1)  # (t, 3, 3)
    edge_len = np.stack(
        [np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1), np.linalg.norm(a - c, axis=1)],
        axis=1,
    )
    k = np.argmax(edge_len, axis=1)  # longest edge k runs from vertex k to k+1
    t_idx = np.arange(len(tri))
    p0 = tri[t_idx, k]
    p1 = tri[t_idx, (k + 1) % 3]
    p2 = tri[t_idx, (k + 2) % 3]
    base = edge_len[t_idx, k]
    e1 = (p1 - p0) / base[:, None]
    w = p2 - p0
    cx = np.einsum("ij,ij->i", w, e1)
    perp = w - cx[:, None] * e1
    height = np.linalg.norm(perp, axis=1)
    ok = height > 1e-12 * base
    e2 = np.where(ok[:, None], perp / np.where(ok, height, 1.0)[:, None], 0.0)
    nu = np.where(ok, np.ceil(base / step), 0).astype(np.int64)
    nv = np.where(ok, np.ceil(height / step), 0).astype(np.int64)
    cells = nu * nv
    total = int(cells.sum())
    if total == 0:
        return _empty_points()
    tid = np.repeat(t_idx, cells)
    local = np.arange(total) - np.repeat(np.cumsum(cells) - cells, cells)
    iu = local % nu[tid]
    iv = local // nu[tid]
    hu = base[tid] / nu[tid]
    hv = height[tid] / nv[tid]
    u = (iu + rng.random(total)) * hu
    vv = (iv + rng.random(total)) * hv
    frac = vv / height[tid]
    inside = (u >= cx[tid] * frac) & (u <= base[tid] - (base[tid] - cx[tid]) * frac)
    tid, u, vv = tid[inside], u[inside], vv[inside]
    return p0[tid] + u[:, None] * e1[tid] + vv[:, None] * e2[tid]


def _edge_candidates(vertices: np.ndarray, triangles: np.ndarray, step: float) -> np.ndarray:
    """Mesh vertices plus points inside every edge at intervals ``<= step``."""
    edges = np.unique(
        np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1),
        axis=0,
    )
    p0, p1 = vertices[edges[:, 0]], vertices[edges[:, 1]]
    n = np.maximum(1, np.ceil(np.linalg.norm(p1 - p0, axis=1) / step)).astype(np.int64)
    cnt = n - 1
    eid = np.repeat(np.arange(len(edges)), cnt)
    k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt) + 1
    t = (k / n[eid])[:, None]
    return np.concatenate([vertices, p0[eid] + t * (p1[eid] - p0[eid])])


def _voxel_first(points: np.ndarray, cell: float) -> np.ndarray:
    """Keep-mask selecting the first point of every occupied voxel of size ``cell``."""
    if len(points) == 0:
        return np.zeros(0, dtype=bool)
    c = np.floor((points - points.min(axis=0)) / cell).astype(np.int64)
    _, first = np.unique(c, axis=0, return_index=True)
    keep = np.zeros(len(points), dtype=bool)
    keep[first] = True
    return keep


def _winding_numbers(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Generalized winding number of each point w.r.t. triangles ``(a, b, c)``."""
    out = np.zeros(len(points))
    chunk = max(1, int(1_000_000 // max(len(a), 1)))
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk, None, :]
        pa, pb, pc = a[None] - p, b[None] - p, c[None] - p
        la = np.linalg.norm(pa, axis=2)
        lb = np.linalg.norm(pb, axis=2)
        lc = np.linalg.norm(pc, axis=2)
        det = np.einsum("ijk,ijk->ij", pa, np.cross(pb, pc))
        den = (
            la * lb * lc
            + np.einsum("ijk,ijk->ij", pa, pb) * lc
            + np.einsum("ijk,ijk->ij", pa, pc) * lb
            + np.einsum("ijk,ijk->ij", pb, pc) * la
        )
        out[s : s + chunk] = np.arctan2(det, den).sum(axis=1)
    return out / (2.0 * math.pi)


def _segment_dist2(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distance of points ``p (m,1,3)`` to segments ``a-b (1,t,3)``."""
    ab = b - a
    ap = p - a
    den = np.einsum("ijk,ijk->ij", ab, ab)
    tt = np.clip(np.einsum("ijk,ijk->ij", ap, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    d = ap - tt[..., None] * ab
    return np.einsum("ijk,ijk->ij", d, d)


def _surface_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Unsigned distance from each point to the nearest triangle."""
    out = np.full(len(points), np.inf)
    nrm = np.cross(b - a, c - a)
    nn = np.einsum("ij,ij->i", nrm, nrm)
    ok = nn > 0
    chunk = max(1, int(300_000 // max(len(a), 1)))
    A, B, C, N = a[None], b[None], c[None], nrm[None]
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk, None, :]
        d2 = np.minimum(
            np.minimum(_segment_dist2(p, A, B), _segment_dist2(p, B, C)), _segment_dist2(p, C, A)
        )
        inside = ok[None, :]
        for u, w in ((A, B), (B, C), (C, A)):
            inside = inside & (np.einsum("ijk,ijk->ij", np.cross(w - u, p - u), N) >= 0.0)
        hp = np.einsum("ijk,ijk->ij", p - A, N)
        plane2 = hp * hp / np.where(ok, nn, 1.0)[None, :]
        d2 = np.where(inside, np.minimum(d2, plane2), d2)
        out[s : s + chunk] = np.sqrt(d2.min(axis=1))
    return out


@dataclass(frozen=True, eq=False)
class TriangleMesh(Shape):
    """Closed triangle mesh obstacle.

    The mesh is welded (vertices closer than 1e-9 of the bounding-box diagonal
    merge), degenerate triangles are dropped, and it must be closed (every
    edge shared by exactly two triangles) and consistently oriented; triangles
    are reoriented outward.

    Parameters
    ----------
    vertices : (n, 3) array
    triangles : (t, 3) integer array
    source : file name used in error messages (``None`` for in-memory meshes)
    feature_angle : dihedral angle in degrees above which an edge is a sharp
        feature; feature edges and corners are sampled explicitly.
    seed : random seed of the Poisson-disk surface sampling (deterministic)
    """

    vertices: np.ndarray
    triangles: np.ndarray
    source: str | None = None
    feature_angle: float = 30.0
    seed: int = 0

    def __post_init__(self) -> None:
        prefix = f"mesh file {self.source}: " if self.source else "mesh: "
        v, t = _clean_mesh(self.vertices, self.triangles, prefix)
        v.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "triangles", t)

    @classmethod
    def from_file(
        cls,
        path: Union[str, os.PathLike],
        scale: Union[float, ArrayLike3] = 1.0,
        translate: ArrayLike3 = (0.0, 0.0, 0.0),
        **kwargs,
    ) -> "TriangleMesh":
        """Read an OBJ/STL (any meshio format) and apply ``x * scale + translate``.

        Raises
        ------
        GeometryError
            ``"mesh file <path>: <reason>"`` for a missing or unreadable file,
            a mesh without triangles, or a mesh that is not closed.
        """
        p = os.fspath(path)
        prefix = f"mesh file {p}: "
        if not os.path.exists(p):
            raise GeometryError(prefix + "file not found")
        if not os.path.isfile(p):
            raise GeometryError(prefix + "not a regular file")
        try:
            import meshio

            with np.errstate(all="ignore"):  # meshio's STL format sniffing overflows
                mesh = meshio.read(p)
        except Exception as exc:  # meshio raises many exception types
            raise GeometryError(f"{prefix}cannot read ({type(exc).__name__}: {exc})") from exc
        pts = np.asarray(mesh.points, dtype=np.float64)
        if pts.ndim == 2 and pts.shape[1] == 2:
            pts = np.column_stack([pts, np.zeros(len(pts))])
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise GeometryError(f"{prefix}unsupported point array shape {pts.shape}")
        tris = _triangles_from_cells(mesh.cells)
        if len(tris) == 0:
            raise GeometryError(prefix + "mesh contains no triangles")
        sc = np.asarray(scale, dtype=np.float64).reshape(-1)
        if sc.size not in (1, 3) or not np.all(np.isfinite(sc)) or np.any(sc == 0):
            raise GeometryError(f"{prefix}scale must be a non-zero number or 3 numbers, got {scale!r}")
        pts = pts * sc + np.array(_vec3(translate, "translate"))
        return cls(pts, tris, source=p, **kwargs)

    # -- geometry -----------------------------------------------------------

    def _corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = self.triangles
        return self.vertices[t[:, 0]], self.vertices[t[:, 1]], self.vertices[t[:, 2]]

    def area(self) -> float:
        """Total surface area."""
        a, b, c = self._corners()
        return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())

    def volume(self) -> float:
        """Enclosed volume."""
        return _signed_volume(self.vertices - self.vertices.mean(axis=0), self.triangles)

    def _feature_edges(self) -> np.ndarray:
        """Undirected edges ``(e, 2)`` whose dihedral angle exceeds ``feature_angle``."""
        t = self.triangles
        a, b, c = self._corners()
        nrm = np.cross(b - a, c - a)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0)
        edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
        tri_id = np.tile(np.arange(len(t)), 3)
        order = np.lexsort((edges[:, 1], edges[:, 0]))
        e, tid = edges[order], tri_id[order]
        # closed manifold: each undirected edge appears exactly twice, adjacent
        e0, t0, t1 = e[0::2], tid[0::2], tid[1::2]
        cosang = np.einsum("ij,ij->i", nrm[t0], nrm[t1])
        sharp = cosang < math.cos(math.radians(self.feature_angle))
        return e0[sharp]

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Poisson-disk boundary particles, about one per ``spacing**2`` of area.

        Corners and sharp feature edges are sampled first at ``~spacing``
        (near-duplicates closer than ``0.5 * spacing`` removed); the faces are
        then filled from dense stratified candidates (about 9 per
        ``spacing**2``, plus points along every edge) by greedy thinning in
        random order with exclusion radius ``0.76 * spacing`` (Poisson-disk
        sampling), which gives about one particle per ``spacing**2``.
        """
        s = _positive(spacing, "spacing")
        v = self.vertices
        rng = np.random.default_rng(self.seed)
        # 1. sharp features: corners first, then points along feature edges
        fe = self._feature_edges()
        feat_pts = _empty_points()
        if len(fe):
            deg = np.bincount(fe.reshape(-1), minlength=len(v))
            corners = v[(deg > 0) & (deg != 2)]
            seg = [corners]
            p0, p1 = v[fe[:, 0]], v[fe[:, 1]]
            lengths = np.linalg.norm(p1 - p0, axis=1)
            counts = np.maximum(1, np.round(lengths / s)).astype(np.int64)
            for n in np.unique(counts):
                m = counts == n
                tt = np.arange(n + 1, dtype=np.float64) / n
                seg.append((p0[m, None, :] + tt[None, :, None] * (p1 - p0)[m, None, :]).reshape(-1, 3))
            feat_pts = np.concatenate(seg)
            feat_pts = feat_pts[_thin_mask(feat_pts, 0.5 * s)]
        # 2. dense jittered candidates on the faces and all edges
        r_face = 0.76 * s
        cand_pts = np.concatenate(
            [_edge_candidates(v, self.triangles, s / 3.0), _face_candidates(*self._corners(), s / 3.0, rng)]
        )
        cand_pts = cand_pts[_voxel_first(cand_pts, s / 3.0)]  # bound the density on fine meshes
        if len(feat_pts):
            ia, _ = _pairs_within(cand_pts, feat_pts, r_face)
            keep = np.ones(len(cand_pts), dtype=bool)
            keep[ia] = False
            cand_pts = cand_pts[keep]
        rank = rng.permutation(len(cand_pts))
        face_pts = cand_pts[_thin_mask(cand_pts, r_face, rank)]
        return np.concatenate([feat_pts, face_pts]).astype(np.float64)

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Inside by generalized winding number (> 0.5), or within ``margin`` of the surface."""
        p = _as_points(points)
        mg = max(float(margin), 0.0)
        lo, hi = self.bounds()
        out = np.zeros(len(p), dtype=bool)
        near = np.all((p >= lo - mg) & (p <= hi + mg), axis=1)
        idx = np.nonzero(near)[0]
        if len(idx) == 0:
            return out
        a, b, c = self._corners()
        out[idx] = _winding_numbers(p[idx], a, b, c) > 0.5
        if mg > 0.0:
            rest = idx[~out[idx]]
            if len(rest):
                out[rest] = _surface_distance(p[rest], a, b, c) <= mg
        return out

    def surface_mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """The (welded, outward oriented) mesh itself (``resolution`` unused)."""
        return self.vertices.copy(), self.triangles.copy()

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0).copy(), self.vertices.max(axis=0).copy()


# ---------------------------------------------------------------------------
# container walls
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class DomainWalls(Shape):
    """The container box ``[lo, hi]`` holding the fluid; walls sampled from outside.

    Parameters
    ----------
    lo, hi : domain corners
    open_top : leave out the ``+y`` face (``y`` is up)
    periodic : per axis; a periodic axis has no walls on its faces and the
        other walls tile periodically along it (positions
        ``lo + spacing * (k + 0.5)``), so its length must be a multiple of the
        sampling spacing.
    layers : number of wall layers; layer ``l`` lies ``l * spacing`` outside
        the face planes (layer 0 on the planes).
    """

    lo: Vec3
    hi: Vec3
    open_top: bool = False
    periodic: tuple[bool, bool, bool] = (False, False, False)
    layers: int = 1

    def __post_init__(self) -> None:
        lo = _vec3(self.lo, "DomainWalls.lo")
        hi = _vec3(self.hi, "DomainWalls.hi")
        if not all(h > l for l, h in zip(lo, hi)):
            raise GeometryError(f"DomainWalls: hi {hi} must exceed lo {lo} on every axis")
        per = tuple(bool(x) for x in self.periodic)
        if len(per) != 3:
            raise GeometryError(f"DomainWalls.periodic must have 3 entries, got {self.periodic!r}")
        if int(self.layers) != self.layers or int(self.layers) < 1:
            raise GeometryError(f"DomainWalls.layers must be a positive integer, got {self.layers!r}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "periodic", per)
        object.__setattr__(self, "open_top", bool(self.open_top))
        object.__setattr__(self, "layers", int(self.layers))

    def _faces(self) -> list[tuple[int, int]]:
        """Wall faces ``(axis, side)`` present."""
        faces = []
        for a in range(3):
            if self.periodic[a]:
                continue
            faces.append((a, 0))
            if not (a == 1 and self.open_top):
                faces.append((a, 1))
        return faces

    def periodic_count(self, spacing: float) -> tuple[int, int, int]:
        """Particles per periodic axis (``L / spacing``); 0 for non-periodic axes.

        Raises
        ------
        GeometryError
            if a periodic length is not an integer multiple of ``spacing``.
        """
        s = _positive(spacing, "spacing")
        out = []
        for a in range(3):
            if not self.periodic[a]:
                out.append(0)
                continue
            ratio = (self.hi[a] - self.lo[a]) / s
            n = int(round(ratio))
            if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
                raise GeometryError(
                    f"DomainWalls: periodic axis {'xyz'[a]} length {self.hi[a] - self.lo[a]!r} "
                    f"is not an integer multiple of spacing {s!r}"
                )
            out.append(n)
        return tuple(out)  # type: ignore[return-value]

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Wall particles on the face planes and ``layers - 1`` outer layers.

        Non-periodic axes of each layer are split into
        ``max(1, round(L / spacing))`` equal intervals (edges and corners
        included); periodic axes use ``lo + spacing * (k + 0.5)``.
        """
        s = _positive(spacing, "spacing")
        nper = self.periodic_count(s)
        faces = self._faces()
        if not faces:
            return _empty_points()
        lo, hi = np.array(self.lo), np.array(self.hi)
        blocks = []
        for layer in range(self.layers):
            coords = []
            for a in range(3):
                if self.periodic[a]:
                    coords.append(lo[a] + s * (np.arange(nper[a]) + 0.5))
                    continue
                l_a = lo[a] - layer * s
                h_a = hi[a] if (a == 1 and self.open_top) else hi[a] + layer * s
                coords.append(np.linspace(l_a, h_a, _axis_count(h_a - l_a, s) + 1))
            blocks.append(_grid_surface(coords, faces))
        pts = np.concatenate(blocks)
        return pts[_thin_mask(pts, 0.5 * s)]

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points inside the domain box (the fluid region).

        With ``margin > 0`` a point must also be at least ``margin`` away from
        every wall (periodic faces and the open top are not walls). Periodic
        axes use the half-open interval ``[lo, hi)``.
        """
        p = _as_points(points)
        mg = max(float(margin), 0.0)
        ok = np.ones(len(p), dtype=bool)
        for a in range(3):
            x = p[:, a]
            if self.periodic[a]:
                ok &= (x >= self.lo[a]) & (x < self.hi[a])
                continue
            top = self.hi[a] if (a == 1 and self.open_top) else self.hi[a] - mg
            ok &= (x >= self.lo[a] + mg) & (x <= top)
        return ok

    def surface_mesh(self, resolution: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Two triangles per wall face of the box (``resolution`` unused)."""
        return _box_mesh(np.array(self.lo), np.array(self.hi), self._faces())

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.lo), np.array(self.hi)
