"""Closed triangle-mesh obstacles: reading (meshio), welding and watertightness checks,
Poisson-disk surface sampling and inside tests (generalized winding number).

:class:`TriangleMesh` has the :class:`turbsph.solver.shapes.Shape` interface; use it through
:mod:`turbsph.solver.geometry`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Union

import numpy as np

from .point_sets import close_pairs, group_offsets, pairs_within, thin_mask, voxel_first
from .shapes import ArrayLike3, GeometryError, Shape, as_points, clamp_margin, empty_points, positive, spaced, vec3

__all__ = ["TriangleMesh"]


# ---------------------------------------------------------------------------
# triangle arrays
# ---------------------------------------------------------------------------


def _triangle_corners(v: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three corner points ``(a, b, c)`` of every triangle."""
    return v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]


def _directed_edges(t: np.ndarray) -> np.ndarray:
    """The ``(3 t, 2)`` directed edges of the triangles: all first edges, then all second, then all third."""
    return np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])


def _enclosed_volume(v: np.ndarray, t: np.ndarray) -> float:
    """Signed volume enclosed by the triangles (positive when oriented outward), about the vertex mean."""
    a, b, c = _triangle_corners(v - v.mean(axis=0), t)
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _xyz(points) -> np.ndarray:
    """Points as float64, ``(n, 2)`` ones given ``z = 0``; any other shape is left for the caller to reject."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 2 and p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    return p


def _segment_points(p0: np.ndarray, p1: np.ndarray, n: np.ndarray, ends: bool) -> np.ndarray:
    """``p0 + (k / n) (p1 - p0)`` on every segment in turn, ``k = 0 .. n`` with ``ends``, else ``1 .. n - 1``."""
    first = 0 if ends else 1
    cnt = n + 1 - 2 * first
    sid = np.repeat(np.arange(len(p0)), cnt)
    t = ((group_offsets(cnt) + first) / n[sid])[:, None]
    return p0[sid] + t * (p1[sid] - p0[sid])


# ---------------------------------------------------------------------------
# reading and cleaning
# ---------------------------------------------------------------------------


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


def _weld(points: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tol``; return ``(unique_points, inverse)``."""
    n = len(points)
    label = np.arange(n)
    if n and tol > 0.0:
        i, j = close_pairs(points, tol)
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


def _check_watertight(t: np.ndarray, prefix: str) -> None:
    """GeometryError unless every edge is shared by exactly two triangles, traversed once each way."""
    directed = _directed_edges(t)
    _, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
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


def _clean_mesh(vertices: np.ndarray, triangles: np.ndarray, prefix: str) -> tuple[np.ndarray, np.ndarray]:
    """Weld, drop unused vertices and degenerate triangles, check closedness/orientation, orient outward."""
    v = _xyz(vertices)
    t = np.asarray(triangles)
    if v.ndim != 2 or v.shape[1] != 3:
        raise GeometryError(f"{prefix}vertices must have shape (n, 3), got {v.shape}")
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
    _check_watertight(t, prefix)
    vol = _enclosed_volume(v, t)
    if not abs(vol) > 1e-12 * max(diag, 1e-300) ** 3:
        raise GeometryError(f"{prefix}mesh encloses no volume")
    if vol < 0:
        t = t[:, ::-1].copy()
    return v, t


# ---------------------------------------------------------------------------
# surface sampling candidates
# ---------------------------------------------------------------------------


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
        return empty_points()
    tid = np.repeat(t_idx, cells)
    local = group_offsets(cells)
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
    edges = np.unique(np.sort(_directed_edges(triangles), axis=1), axis=0)
    p0, p1 = vertices[edges[:, 0]], vertices[edges[:, 1]]
    n = np.maximum(1, np.ceil(np.linalg.norm(p1 - p0, axis=1) / step)).astype(np.int64)
    return np.concatenate([vertices, _segment_points(p0, p1, n, ends=False)])


# ---------------------------------------------------------------------------
# inside and distance tests
# ---------------------------------------------------------------------------


def _point_chunks(n_points: int, n_triangles: int, budget: int) -> list[slice]:
    """Slices of the points so that a chunk times the triangles stays within ``budget`` pairs."""
    step = max(1, int(budget // max(n_triangles, 1)))
    return [slice(s, s + step) for s in range(0, n_points, step)]


def _winding_numbers(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Generalized winding number of each point w.r.t. triangles ``(a, b, c)``."""
    out = np.zeros(len(points))
    for chunk in _point_chunks(len(points), len(a), 1_000_000):
        p = points[chunk, None, :]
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
        out[chunk] = np.arctan2(det, den).sum(axis=1)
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
    A, B, C, N = a[None], b[None], c[None], nrm[None]
    for chunk in _point_chunks(len(points), len(a), 300_000):
        p = points[chunk, None, :]
        d2 = np.minimum(
            np.minimum(_segment_dist2(p, A, B), _segment_dist2(p, B, C)), _segment_dist2(p, C, A)
        )
        inside = ok[None, :]
        for u, w in ((A, B), (B, C), (C, A)):
            inside = inside & (np.einsum("ijk,ijk->ij", np.cross(w - u, p - u), N) >= 0.0)
        hp = np.einsum("ijk,ijk->ij", p - A, N)
        plane2 = hp * hp / np.where(ok, nn, 1.0)[None, :]
        d2 = np.where(inside, np.minimum(d2, plane2), d2)
        out[chunk] = np.sqrt(d2.min(axis=1))
    return out


# ---------------------------------------------------------------------------
# the shape
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TriangleMesh(Shape):
    """Closed triangle mesh obstacle.

    The mesh is welded (vertices closer than 1e-9 of the bounding-box diagonal
    merge), degenerate triangles are dropped, and it must be closed (every
    edge shared by exactly two triangles) and consistently oriented; triangles
    are reoriented outward. ``source`` names the file in error messages,
    ``feature_angle`` (degrees) is the dihedral angle above which an edge is a
    sharp feature sampled explicitly, ``seed`` seeds the (deterministic)
    Poisson-disk sampling.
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

        Raises GeometryError ``"mesh file <path>: <reason>"`` for a missing or unreadable
        file, a mesh without triangles, or a mesh that is not closed.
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
        pts = _xyz(mesh.points)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise GeometryError(f"{prefix}unsupported point array shape {pts.shape}")
        tris = _triangles_from_cells(mesh.cells)
        if len(tris) == 0:
            raise GeometryError(prefix + "mesh contains no triangles")
        sc = np.asarray(scale, dtype=np.float64).reshape(-1)
        if sc.size not in (1, 3) or not np.all(np.isfinite(sc)) or np.any(sc == 0):
            raise GeometryError(f"{prefix}scale must be a non-zero number or 3 numbers, got {scale!r}")
        pts = pts * sc + np.array(vec3(translate, "translate"))
        return cls(pts, tris, source=p, **kwargs)

    def _corners(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _triangle_corners(self.vertices, self.triangles)

    def area(self) -> float:
        """Total surface area."""
        a, b, c = self._corners()
        return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())

    def volume(self) -> float:
        """Enclosed volume."""
        return _enclosed_volume(self.vertices, self.triangles)

    def _feature_edges(self) -> np.ndarray:
        """Undirected edges ``(e, 2)`` whose dihedral angle exceeds ``feature_angle``."""
        t = self.triangles
        a, b, c = self._corners()
        nrm = np.cross(b - a, c - a)
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0)
        edges = np.sort(_directed_edges(t), axis=1)
        tri_id = np.tile(np.arange(len(t)), 3)
        order = np.lexsort((edges[:, 1], edges[:, 0]))
        e, tid = edges[order], tri_id[order]
        # closed manifold: each undirected edge appears exactly twice, adjacent
        e0, t0, t1 = e[0::2], tid[0::2], tid[1::2]
        cosang = np.einsum("ij,ij->i", nrm[t0], nrm[t1])
        sharp = cosang < math.cos(math.radians(self.feature_angle))
        return e0[sharp]

    def _feature_points(self, spacing: float) -> np.ndarray:
        """Corners, then points along the sharp feature edges (shortest first) at ~spacing, :func:`spaced`."""
        v, fe = self.vertices, self._feature_edges()
        if len(fe) == 0:
            return empty_points()
        deg = np.bincount(fe.reshape(-1), minlength=len(v))
        corners = v[(deg > 0) & (deg != 2)]
        p0, p1 = v[fe[:, 0]], v[fe[:, 1]]
        counts = np.maximum(1, np.round(np.linalg.norm(p1 - p0, axis=1) / spacing)).astype(np.int64)
        order = np.argsort(counts, kind="stable")  # edges of fewer points first, then in edge order
        along = _segment_points(p0[order], p1[order], counts[order], ends=True)
        return spaced(np.concatenate([corners, along]), spacing)

    def sample_surface(self, spacing: float) -> np.ndarray:
        """Poisson-disk boundary particles, about one per ``spacing**2`` of area.

        Corners and sharp feature edges are sampled first at ``~spacing``
        (near-duplicates closer than ``0.5 * spacing`` removed); the faces are
        then filled from dense stratified candidates (about 9 per
        ``spacing**2``, plus points along every edge) by greedy thinning in
        random order with exclusion radius ``0.76 * spacing`` (Poisson-disk
        sampling), which gives about one particle per ``spacing**2``.
        """
        s = positive(spacing, "spacing")
        rng = np.random.default_rng(self.seed)
        feat_pts = self._feature_points(s)
        r_face = 0.76 * s
        cand_pts = np.concatenate(
            [_edge_candidates(self.vertices, self.triangles, s / 3.0), _face_candidates(*self._corners(), s / 3.0, rng)]
        )
        cand_pts = cand_pts[voxel_first(cand_pts, s / 3.0)]  # bound the density on fine meshes
        if len(feat_pts):
            ia, _ = pairs_within(cand_pts, feat_pts, r_face)
            keep = np.ones(len(cand_pts), dtype=bool)
            keep[ia] = False
            cand_pts = cand_pts[keep]
        rank = rng.permutation(len(cand_pts))
        face_pts = cand_pts[thin_mask(cand_pts, r_face, rank)]
        return np.concatenate([feat_pts, face_pts]).astype(np.float64)

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Inside by generalized winding number (> 0.5), or within ``margin`` of the surface."""
        p = as_points(points)
        mg = clamp_margin(margin)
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
