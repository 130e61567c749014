"""The fluid a run starts from: lattice blocks less what lies in obstacles, and the analytic initial flows."""

from __future__ import annotations

import math

import numpy as np

from . import geometry
from .health import SimulationError


def taylor_green_velocity(kind: str, x: np.ndarray, amplitude: float, wavelength: float, lo) -> np.ndarray:
    """The Taylor-Green field at ``x`` (2D: about the domain's lower corner; 3D: about the origin)."""
    k = 2.0 * math.pi / wavelength
    v = np.zeros_like(x, dtype=np.float64)
    if kind == "taylor_green_3d":
        X, Y, Z = (x[:, a] * k for a in range(3))
        v[:, 0] = amplitude * np.sin(X) * np.cos(Y) * np.cos(Z)
        v[:, 1] = -amplitude * np.cos(X) * np.sin(Y) * np.cos(Z)
    else:
        px, py = (x[:, 0] - lo[0]) * k, (x[:, 1] - lo[1]) * k
        v[:, 0] = -amplitude * np.cos(px) * np.sin(py)
        v[:, 1] = amplitude * np.sin(px) * np.cos(py)
    return v


def initial_fluid(scene, shapes) -> tuple[np.ndarray, np.ndarray, int]:
    """Positions and velocities (float64) of the starting fluid, and how many lattice sites fell inside obstacles.

    Each fluid block is a lattice of the scene's spacing; overlapping blocks keep one particle per
    site; sites within half a spacing of an obstacle are dropped; an ``initial_flow`` is added on top.
    """
    d = scene.particles.spacing
    xs, vs = [], []
    for blk in scene.fluid_blocks:
        pts = geometry.fill_box(blk.lo, blk.hi, d)
        xs.append(pts)
        vs.append(np.tile(np.asarray(blk.velocity, dtype=np.float64), (len(pts), 1)))
    x = np.concatenate(xs) if xs else np.zeros((0, 3))
    v = np.concatenate(vs) if vs else np.zeros((0, 3))
    if len(x):
        key = np.round((x - np.asarray(scene.domain.lo)) / d * 2.0).astype(np.int64)
        _, keep = np.unique(key, axis=0, return_index=True)
        keep.sort()
        x, v = x[keep], v[keep]
    inside = np.ones(len(x), dtype=bool)
    for shape in shapes:
        inside &= ~shape.contains(x, margin=0.5 * d)
    removed = int((~inside).sum())
    x, v = x[inside], v[inside]
    flow = scene.initial_flow
    if flow is not None and flow.kind in ("taylor_green_2d", "taylor_green_3d"):
        v = v + taylor_green_velocity(flow.kind, x, flow.amplitude, flow.wavelength, scene.domain.lo)
    if len(x) == 0 and not scene.emitters:
        raise SimulationError("the scene has no fluid particles left (all fluid blocks lie inside obstacles)")
    return x, v, removed


def lattice_estimate(scene) -> int:
    """Fluid particles the blocks hold before overlaps and obstacles are removed (for the memory pre-check)."""
    d = scene.particles.spacing
    return sum(int(np.prod([(h - l) / d for l, h in zip(b.lo, b.hi)])) for b in scene.fluid_blocks)


def _lattice_columns(x: np.ndarray, gravity, spacing: float) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """|g|, the unit vector against gravity, each particle's height along it, and its lattice column (sites whole
    spacings apart across gravity)."""
    g = float(np.linalg.norm(gravity))
    up = -np.asarray(gravity, dtype=np.float64) / g
    height = x @ up
    across = x - np.outer(height, up)  # position in the plane normal to gravity
    keys = np.round((across - across.min(axis=0)) / spacing).astype(np.int64)
    _, column = np.unique(keys, axis=0, return_inverse=True)
    return g, up, height, column.reshape(-1)


def _column_tait_density(g: float, height: np.ndarray, column: np.ndarray, spacing: float, rest_density: float, stiffness: float,
                         exponent: float) -> np.ndarray:
    """The Tait density of rho0 g (top of the particle's column + d/2 - its height)."""
    top = np.full(column.max() + 1, -np.inf)
    np.maximum.at(top, column, height)
    depth = top[column] + 0.5 * spacing - height
    return rest_density * (1.0 + rest_density * g * depth / stiffness) ** (1.0 / exponent)


def hydrostatic_density(x: np.ndarray, gravity, spacing: float, rest_density: float, stiffness: float, exponent: float) -> np.ndarray:
    """rho_i = rho0 (1 + rho0 |g| depth_i / C_B)^(1/gamma): the Tait density of the hydrostatic pressure (float64).

    depth_i is the height of the top of particle i's water column above it (the highest particle of the column of
    cells ``spacing`` wide, across gravity, plus half a spacing). Without gravity every particle gets rho0.
    """
    if len(x) == 0 or float(np.linalg.norm(gravity)) == 0.0:
        return np.full(len(x), rest_density, dtype=np.float64)
    g, _, height, column = _lattice_columns(x, gravity, spacing)
    return _column_tait_density(g, height, column, spacing, rest_density, stiffness, exponent)


def hydrostatic_compression(x: np.ndarray, gravity, spacing: float, rest_density: float, stiffness: float, exponent: float) -> np.ndarray:
    """The lattice compressed along gravity to the hydrostatic Tait density: every gap of a column, from one spacing
    below its lowest particle (the floor's first wall layer) up, shrinks by rho0 / rho of the gap's mid-depth, so the
    particles' volumes m / rho match the spacing they occupy (float64; a copy). Without gravity the positions come
    back unchanged."""
    x = np.array(x, dtype=np.float64, copy=True)
    if len(x) == 0 or float(np.linalg.norm(gravity)) == 0.0:
        return x
    g, up, height, column = _lattice_columns(x, gravity, spacing)
    rho = _column_tait_density(g, height, column, spacing, rest_density, stiffness, exponent)
    order = np.lexsort((height, column))
    h, c, r = height[order], column[order], rho[order]
    gap = np.diff(h) * (2.0 * rest_density / (r[1:] + r[:-1]))
    gap[c[1:] != c[:-1]] = 0.0  # a new column starts at its own lowest particle
    shifted = np.concatenate([[0.0], np.cumsum(gap)])
    start = np.concatenate([[True], c[1:] != c[:-1]])
    base_index = np.maximum.accumulate(np.where(start, np.arange(len(h)), 0))
    # the gap below the lowest particle (to the wall layer one spacing under it) shrinks too
    new_h = h[base_index] - spacing * (1.0 - rest_density / r[base_index]) + shifted - shifted[base_index]
    x[order] += np.outer(new_h - h, up)
    return x
