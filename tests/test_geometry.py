"""Tests for solver.geometry (boundary sampling and shape tests) and its modules shapes, mesh, walls, point_sets."""

from __future__ import annotations

import math
from pathlib import Path

import meshio
import numpy as np
import pytest

from turbsph.solver.geometry import (
    Box,
    Cylinder,
    DomainWalls,
    GeometryError,
    Sphere,
    TriangleMesh,
    box_lattice_shape,
    fill_box,
)
from turbsph.solver.point_sets import pairs_within, thin_mask

# ---------------------------------------------------------------------------
# helpers (brute force, independent of the module's cell hash)
# ---------------------------------------------------------------------------


def nearest_distances(p: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
    """Distance of every point of ``p`` to its nearest neighbour in ``q`` (or in ``p``)."""
    self_query = q is None
    q = p if q is None else q
    out = np.empty(len(p))
    for s in range(0, len(p), 512):
        d = np.linalg.norm(p[s : s + 512, None, :] - q[None, :, :], axis=2)
        if self_query:
            d[np.arange(d.shape[0]), np.arange(s, s + d.shape[0])] = np.inf
        out[s : s + 512] = d.min(axis=1)
    return out


def check_spacing_stats(p: np.ndarray, spacing: float, area: float) -> None:
    assert p.dtype == np.float64 and p.ndim == 2 and p.shape[1] == 3
    nn = nearest_distances(p)
    assert nn.min() >= 0.5 * spacing
    assert nn.max() <= 1.5 * spacing
    assert abs(len(p) * spacing**2 / area - 1.0) < 0.15


def icosphere(radius: float, subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """Outward oriented icosphere centred at the origin."""
    t = (1.0 + 5.0**0.5) / 2.0
    verts = [
        [-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
        [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
        [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1],
    ]
    faces = [
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ]
    v = [np.array(x, float) / np.linalg.norm(x) for x in verts]
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = v[a] + v[b]
                v.append(m / np.linalg.norm(m))
                cache[key] = len(v) - 1
            return cache[key]

        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        faces = new
    return np.array(v) * radius, np.array(faces, dtype=np.int64)


def mesh_area(v: np.ndarray, t: np.ndarray) -> float:
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def signed_volume(v: np.ndarray, t: np.ndarray) -> float:
    a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def write_mesh(path: Path, v: np.ndarray, t: np.ndarray) -> Path:
    meshio.write_points_cells(str(path), v, [("triangle", t)])
    return path


def box_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Signed distance to an axis-aligned box (negative inside)."""
    q = np.maximum(lo - p, p - hi)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


RNG_SEED = 1234

# ---------------------------------------------------------------------------
# Box
# ---------------------------------------------------------------------------


def test_box_surface_samples():
    lo, hi, s = np.array([0.1, -0.2, 0.0]), np.array([0.4, 0.0, 0.1]), 0.01
    p = Box(lo, hi).sample_surface(s)
    d = box_distance(p, lo, hi)
    assert np.abs(d).max() < 1e-9
    ext = hi - lo
    area = 2 * (ext[0] * ext[1] + ext[1] * ext[2] + ext[0] * ext[2])
    check_spacing_stats(p, s, area)
    # all 8 corners are sampled
    for c in range(8):
        corner = np.where([(c >> a) & 1 for a in range(3)], hi, lo)
        assert np.min(np.linalg.norm(p - corner, axis=1)) < 1e-12


def test_box_surface_coverage():
    lo, hi, s = np.zeros(3), np.array([0.2, 0.13, 0.07]), 0.01
    p = Box(lo, hi).sample_surface(s)
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(lo, hi, (2000, 3))
    axis = rng.integers(0, 3, len(q))
    side = rng.integers(0, 2, len(q))
    q[np.arange(len(q)), axis] = np.where(side == 1, hi[axis], lo[axis])
    assert nearest_distances(q, p).max() < s


def test_box_contains_matches_analytic():
    lo, hi = np.array([-0.1, 0.0, 0.2]), np.array([0.3, 0.5, 0.4])
    box = Box(lo, hi)
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(lo - 0.2, hi + 0.2, (5000, 3))
    expected = np.all((q >= lo) & (q <= hi), axis=1)
    assert np.array_equal(box.contains(q), expected)
    d = box_distance(q, lo, hi)
    mg = 0.05
    got = box.contains(q, margin=mg)
    sel = np.abs(d - mg) > 1e-9
    assert np.array_equal(got[sel], (d <= mg)[sel])
    assert got.sum() > expected.sum()


def test_box_invalid():
    with pytest.raises(GeometryError):
        Box((0, 0, 0), (1, 0, 1))
    assert issubclass(GeometryError, ValueError)


# ---------------------------------------------------------------------------
# Sphere
# ---------------------------------------------------------------------------


def test_sphere_surface_samples():
    c, r, s = np.array([0.3, 0.2, -0.1]), 0.1, 0.01
    p = Sphere(c, r).sample_surface(s)
    assert np.abs(np.linalg.norm(p - c, axis=1) - r).max() < 1e-9
    check_spacing_stats(p, s, 4 * math.pi * r * r)
    rng = np.random.default_rng(RNG_SEED)
    u = rng.normal(size=(2000, 3))
    q = c + r * u / np.linalg.norm(u, axis=1, keepdims=True)
    assert nearest_distances(q, p).max() < s


def test_sphere_contains_matches_analytic():
    c, r = np.array([0.0, 1.0, 0.0]), 0.25
    sph = Sphere(c, r)
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(c - 0.4, c + 0.4, (5000, 3))
    d = np.linalg.norm(q - c, axis=1)
    assert np.array_equal(sph.contains(q), d <= r)
    assert np.array_equal(sph.contains(q, margin=0.05), d <= r + 0.05)


# ---------------------------------------------------------------------------
# Cylinder
# ---------------------------------------------------------------------------


def cylinder_coords(p: np.ndarray, base: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = p - base
    t = d @ axis
    rho = np.linalg.norm(d - t[:, None] * axis, axis=1)
    return t, rho


@pytest.mark.parametrize("axis", ["y", (1.0, 2.0, 3.0)])
def test_cylinder_surface_samples(axis):
    base, r, h, s = np.array([0.1, 0.0, 0.2]), 0.05, 0.3, 0.01
    cyl = Cylinder(base, axis, r, h)
    a = np.array(cyl.axis)
    assert abs(np.linalg.norm(a) - 1.0) < 1e-12
    p = cyl.sample_surface(s)
    t, rho = cylinder_coords(p, base, a)
    on_side = (np.abs(rho - r) < 1e-9) & (t > -1e-9) & (t < h + 1e-9)
    on_cap = ((np.abs(t) < 1e-9) | (np.abs(t - h) < 1e-9)) & (rho < r + 1e-9)
    assert np.all(on_side | on_cap)
    check_spacing_stats(p, s, 2 * math.pi * r * h + 2 * math.pi * r * r)
    assert on_cap.sum() > 100  # caps sampled
    # rims (edges) are sampled
    rim = (np.abs(rho - r) < 1e-9) & (np.abs(t - h) < 1e-9)
    assert rim.sum() >= round(2 * math.pi * r / s)


def test_cylinder_uncapped_and_contains():
    base, r, h = np.zeros(3), 0.1, 0.5
    a = np.array([0.0, 0.6, 0.8])
    cyl = Cylinder(base, a, r, h, capped=False)
    p = cyl.sample_surface(0.02)
    t, rho = cylinder_coords(p, base, a)
    assert np.abs(rho - r).max() < 1e-9
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(-0.6, 0.6, (8000, 3))
    t, rho = cylinder_coords(q, base, a)
    assert np.array_equal(cyl.contains(q), (t >= 0) & (t <= h) & (rho <= r))
    dr = np.maximum(rho - r, 0)
    dt = np.maximum(np.maximum(-t, t - h), 0)
    dist = np.hypot(dr, dt)
    got = cyl.contains(q, margin=0.05)
    sel = np.abs(dist - 0.05) > 1e-9
    assert np.array_equal(got[sel], (dist <= 0.05)[sel])
    with pytest.raises(GeometryError):
        Cylinder(base, "w", r, h)
    with pytest.raises(GeometryError):
        Cylinder(base, (0, 0, 0), r, h)


# ---------------------------------------------------------------------------
# surface meshes of analytic shapes
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "shape, volume",
    [
        (Box((0, 0, 0), (0.3, 0.2, 0.1)), 0.3 * 0.2 * 0.1),
        (Sphere((0.1, 0.2, 0.3), 0.2), 4.0 / 3.0 * math.pi * 0.2**3),
        (Cylinder((0, 0, 0), (0, 0, 1), 0.1, 0.4), math.pi * 0.01 * 0.4),
        (Cylinder((1, 0, 0), "x", 0.1, 0.4), math.pi * 0.01 * 0.4),
    ],
)
def test_surface_mesh_closed_outward(shape, volume):
    v, t = shape.surface_mesh(64)
    assert v.dtype == np.float64 and t.shape[1] == 3
    assert signed_volume(v, t) == pytest.approx(volume, rel=0.02)
    TriangleMesh(v, t)  # closed and consistently oriented, otherwise raises


# ---------------------------------------------------------------------------
# TriangleMesh
# ---------------------------------------------------------------------------


def test_mesh_cube_obj(tmp_path):
    lo, hi = np.array([0.1, 0.0, -0.1]), np.array([0.3, 0.2, 0.1])
    v, t = Box(lo, hi).surface_mesh()
    path = write_mesh(tmp_path / "cube.obj", v, t)
    mesh = TriangleMesh.from_file(path)
    assert mesh.area() == pytest.approx(0.24, rel=1e-9)
    assert mesh.volume() == pytest.approx(0.008, rel=1e-9)
    s = 0.01
    p = mesh.sample_surface(s)
    assert np.abs(box_distance(p, lo, hi)).max() < s / 10
    check_spacing_stats(p, s, 0.24)
    for c in range(8):  # corners kept
        corner = np.where([(c >> a) & 1 for a in range(3)], hi, lo)
        assert np.min(np.linalg.norm(p - corner, axis=1)) < 1e-9
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(lo - 0.05, hi + 0.05, (4000, 3))
    box = Box(lo, hi)
    d = box_distance(q, lo, hi)
    away = np.abs(d) > 1e-6
    assert np.array_equal(mesh.contains(q)[away], box.contains(q)[away])
    away = np.abs(d - 0.02) > 1e-6
    assert np.array_equal(mesh.contains(q, margin=0.02)[away], box.contains(q, margin=0.02)[away])


def test_mesh_from_file_scale_translate(tmp_path):
    v, t = Box((0, 0, 0), (1, 1, 1)).surface_mesh()
    path = write_mesh(tmp_path / "unit.stl", v, t[:, ::-1])  # inward oriented on disk
    mesh = TriangleMesh.from_file(path, scale=0.1, translate=(1.0, 2.0, 3.0))
    lo, hi = mesh.bounds()
    assert np.allclose(lo, [1.0, 2.0, 3.0]) and np.allclose(hi, [1.1, 2.1, 3.1])
    assert mesh.volume() == pytest.approx(1e-3, rel=1e-6)  # reoriented outward


def test_mesh_icosphere_stl(tmp_path):
    r, s = 0.1, 0.01
    v, t = icosphere(r, 3)
    path = write_mesh(tmp_path / "ico.stl", v, t)
    mesh = TriangleMesh.from_file(path)
    assert len(mesh.triangles) == len(t)
    p = mesh.sample_surface(s)
    assert np.abs(np.linalg.norm(p, axis=1) - r).max() < s / 10
    check_spacing_stats(p, s, mesh_area(v, t))
    u = np.random.default_rng(RNG_SEED).normal(size=(2000, 3))
    q = r * u / np.linalg.norm(u, axis=1, keepdims=True)
    assert nearest_distances(q, p).max() < s
    rng = np.random.default_rng(RNG_SEED)
    q = rng.uniform(-0.15, 0.15, (4000, 3))
    d = np.linalg.norm(q, axis=1)
    away = np.abs(d - r) > 0.005
    assert np.array_equal(mesh.contains(q)[away], Sphere((0, 0, 0), r).contains(q)[away])


def test_mesh_not_closed(tmp_path):
    v, t = Box((0, 0, 0), (1, 1, 1)).surface_mesh()
    path = write_mesh(tmp_path / "open_cube.obj", v, t[:-2])  # one face missing
    with pytest.raises(GeometryError) as err:
        TriangleMesh.from_file(path)
    msg = str(err.value)
    assert str(path) in msg and "not closed" in msg and "4 open edges" in msg


def test_mesh_missing_and_unreadable(tmp_path):
    missing = tmp_path / "nope.stl"
    with pytest.raises(GeometryError) as err:
        TriangleMesh.from_file(missing)
    assert str(missing) in str(err.value)
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(b"\x00\x01 this is not an stl file")
    with pytest.raises(GeometryError) as err:
        TriangleMesh.from_file(garbage)
    assert str(garbage) in str(err.value)
    points_only = tmp_path / "points.obj"
    points_only.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(GeometryError) as err:
        TriangleMesh.from_file(points_only)
    assert str(points_only) in str(err.value)


def test_mesh_inconsistent_orientation():
    v, t = Box((0, 0, 0), (1, 1, 1)).surface_mesh()
    t = t.copy()
    t[0] = t[0, ::-1]
    with pytest.raises(GeometryError, match="oriented"):
        TriangleMesh(v, t)


def test_mesh_sampling_fine_triangles():
    """Triangles much smaller than the spacing still give ~area/spacing^2 particles."""
    r, s = 0.1, 0.02
    v, t = icosphere(r, 4)
    p = TriangleMesh(v, t).sample_surface(s)
    check_spacing_stats(p, s, mesh_area(v, t))


# ---------------------------------------------------------------------------
# DomainWalls
# ---------------------------------------------------------------------------


def test_domain_walls_closed_box():
    lo, hi, s = np.zeros(3), np.array([0.3, 0.2, 0.1]), 0.01
    walls = DomainWalls(lo, hi)
    p = walls.sample_surface(s)
    assert np.abs(box_distance(p, lo, hi)).max() < 1e-9
    check_spacing_stats(p, s, 2 * (0.06 + 0.02 + 0.03))
    q = np.random.default_rng(RNG_SEED).uniform(-0.05, 0.35, (3000, 3))
    assert np.array_equal(walls.contains(q), np.all((q >= lo) & (q <= hi), axis=1))
    inner = walls.contains(q, margin=0.02)
    assert np.array_equal(inner, np.all((q >= lo + 0.02) & (q <= hi - 0.02), axis=1))


def test_domain_walls_periodic_z():
    lo, hi, s = np.array([0.0, 0.0, -0.05]), np.array([0.3, 0.2, 0.05]), 0.01
    walls = DomainWalls(lo, hi, periodic=(False, False, True))
    p = walls.sample_surface(s)
    z = p[:, 2]
    # no particles on the z faces, periodic tiling along z
    assert np.all((z > lo[2] + 0.25 * s) & (z < hi[2] - 0.25 * s))
    zmod = np.mod(z - lo[2], s)
    assert np.ptp(zmod) < 1e-9 and abs(zmod[0] - 0.5 * s) < 1e-9
    assert len(np.unique(np.round((z - lo[2]) / s - 0.5))) == 10
    # every (x, y) column holds all 10 periodic positions
    _, counts = np.unique(np.round(p[:, :2] / s * 2).astype(np.int64), axis=0, return_counts=True)
    assert np.all(counts == 10)
    # the x and y walls are all there, edges included
    assert np.abs(box_distance(p, lo, hi)).max() < 1e-9
    xy_on_wall = (
        (np.abs(p[:, 0] - lo[0]) < 1e-9) | (np.abs(p[:, 0] - hi[0]) < 1e-9)
        | (np.abs(p[:, 1] - lo[1]) < 1e-9) | (np.abs(p[:, 1] - hi[1]) < 1e-9)
    )
    assert np.all(xy_on_wall)
    check_spacing_stats(p, s, 2 * (0.3 + 0.2) * 0.1)
    # fluid filled with fill_box tiles the same period
    fluid = fill_box(lo, hi, s)
    assert np.ptp(np.mod(fluid[:, 2] - lo[2], s)) < 1e-9
    with pytest.raises(GeometryError, match="multiple"):
        walls.sample_surface(0.03)


def test_domain_walls_open_top_and_layers():
    lo, hi, s = np.zeros(3), np.array([0.2, 0.2, 0.1]), 0.01
    p = DomainWalls(lo, hi, open_top=True).sample_surface(s)
    top = np.abs(p[:, 1] - hi[1]) < 1e-9
    interior_top = top & (p[:, 0] > 1e-9) & (p[:, 0] < hi[0] - 1e-9) & (p[:, 2] > 1e-9) & (p[:, 2] < hi[2] - 1e-9)
    assert top.sum() > 0 and interior_top.sum() == 0  # only the rim of the side walls
    check_spacing_stats(p, s, 0.2 * 0.1 + 2 * 0.2 * 0.2 + 2 * 0.2 * 0.1)

    lo, hi = np.zeros(3), np.array([0.1, 0.08, 0.05])
    walls3 = DomainWalls(lo, hi, layers=3)
    p3 = walls3.sample_surface(s)
    nn = nearest_distances(p3)
    assert nn.min() >= 0.5 * s and nn.max() <= 1.5 * s
    for k in range(3):
        lo_k, hi_k = lo - k * s, hi + k * s
        layer = np.abs(box_distance(p3, lo_k, hi_k)) < 1e-9
        assert layer.sum() > 0
    assert np.all(box_distance(p3, lo, hi) > -1e-9)  # all layers outside the fluid
    assert p3[:, 0].min() == pytest.approx(-2 * s)

    with pytest.raises(GeometryError):
        DomainWalls(lo, hi, layers=0)


def test_domain_walls_fully_periodic_and_mesh():
    walls = DomainWalls((0, 0, 0), (0.1, 0.1, 0.1), periodic=(True, True, True))
    assert walls.sample_surface(0.01).shape == (0, 3)
    v, t = DomainWalls((0, 0, 0), (1, 1, 1), open_top=True).surface_mesh()
    assert len(t) == 10


# ---------------------------------------------------------------------------
# fill_box
# ---------------------------------------------------------------------------


def test_fill_box_counts():
    lo, s = np.array([0.1, -0.2, 0.3]), 0.01
    p = fill_box(lo, lo + [0.3, 0.2, 0.1], s)
    assert p.shape == (30 * 20 * 10, 3) and p.dtype == np.float64
    assert np.allclose(p.min(axis=0), lo + 0.5 * s)
    assert np.allclose(p.max(axis=0), lo + [0.3, 0.2, 0.1] - 0.5 * s)
    # whole cells only: a width that is not a multiple of the spacing is rounded down
    assert fill_box((0, 0, 0), (0.4, 0.1, 0.1), 0.1).shape == (4, 3)
    assert fill_box((0, 0, 0), (0.399, 0.1, 0.1), 0.1).shape == (3, 3)
    assert fill_box((0, 0, 0), (0.355, 0.1, 0.1), 0.1).shape == (3, 3)
    assert fill_box((0, 0, 0), (0.04, 0.1, 0.1), 0.1).shape == (0, 3)
    q = fill_box((0, 0, 0), (0.37, 0.21, 0.05), 0.02)
    assert np.all((q >= 0.01 - 1e-12) & (q <= np.array([0.37, 0.21, 0.05]) - 0.01 + 1e-12))  # half a spacing from every face
    # the dam break at 10x its particles (spacing 0.00928 in a 0.6 m wide tank: 64.66 spacings)
    r = fill_box((0, 0, 0), (0.4, 0.8, 0.6), 0.00928)
    assert r[:, 2].max() <= 0.6 - 0.5 * 0.00928 + 1e-12 and r.shape[0] == 43 * 86 * 64


def test_box_lattice_shape_is_fill_box_count():
    for lo, hi, s in [((0.1, -0.2, 0.3), (0.4, 0.0, 0.4), 0.01), ((0, 0, 0), (0.399, 0.1, 0.1), 0.1), ((0, 0, 0), (0.4, 0.8, 0.6), 0.00928)]:
        assert math.prod(box_lattice_shape(lo, hi, s)) == len(fill_box(lo, hi, s))
    with pytest.raises(GeometryError, match="below"):
        box_lattice_shape((0, 0, 0), (1, -1, 1), 0.1)


# ---------------------------------------------------------------------------
# point_sets: the cell-hash pair search and greedy thinning behind every sampler
# ---------------------------------------------------------------------------


def brute_pairs(a: np.ndarray, b: np.ndarray, radius: float) -> set[tuple[int, int]]:
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return set(zip(*map(lambda x: x.tolist(), np.nonzero(d < radius))))


@pytest.mark.parametrize("spread", [1.0, 1e7])  # 1e7 / radius cells per axis: the hashed (non-exact) keys
def test_pairs_within_matches_brute_force(spread):
    rng = np.random.default_rng(RNG_SEED)
    centres = rng.uniform(0, spread, (4, 3))
    a = centres[rng.integers(0, 4, 700)] + rng.uniform(-0.2, 0.2, (700, 3))
    b = centres[rng.integers(0, 4, 500)] + rng.uniform(-0.2, 0.2, (500, 3))
    ia, ib = pairs_within(a, b, 0.05, chunk=128)
    got = list(zip(ia.tolist(), ib.tolist()))
    assert len(got) == len(set(got)) and set(got) == brute_pairs(a, b, 0.05)
    assert pairs_within(a, np.zeros((0, 3)), 0.05)[0].shape == (0,)


def test_thin_mask_is_greedy_and_maximal():
    rng = np.random.default_rng(RNG_SEED)
    p = rng.uniform(0, 1, (3000, 3))
    q = p[thin_mask(p, 0.05)]
    assert nearest_distances(q).min() >= 0.05
    assert nearest_distances(p, q).max() < 0.05 + 1e-12  # maximal: every point covered
    small = rng.uniform(0, 0.3, (400, 3))
    for rank in (None, rng.permutation(len(small))):
        want = np.zeros(len(small), dtype=bool)  # the sequential greedy pass it is equivalent to
        for i in range(len(small)) if rank is None else np.argsort(rank):
            kept = small[want]
            want[i] = len(kept) == 0 or np.linalg.norm(kept - small[i], axis=1).min() >= 0.05
        assert np.array_equal(thin_mask(small, 0.05, rank), want)


# ---------------------------------------------------------------------------
# public names: solver.geometry is the one import path of callers
# ---------------------------------------------------------------------------


def test_public_names_import_from_solver_geometry():
    from turbsph.solver import geometry

    used = ["Box", "Sphere", "Cylinder", "TriangleMesh", "DomainWalls", "fill_box", "box_lattice_shape", "GeometryError", "Shape"]
    assert set(used) <= set(geometry.__all__)
    for name in geometry.__all__:
        assert getattr(geometry, name) is not None
    assert not hasattr(geometry, "dedupe_points") and not hasattr(geometry, "remove_overlaps")
    for cls in (Box, Sphere, Cylinder, TriangleMesh, DomainWalls):
        assert issubclass(cls, geometry.Shape)
    assert issubclass(GeometryError, ValueError)
