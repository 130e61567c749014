"""The container's walls (:class:`DomainWalls`) and the regular fluid lattice (:func:`fill_box`).

Use them through :mod:`turbsph.solver.geometry`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .shapes import (
    ArrayLike3,
    GeometryError,
    Shape,
    Vec3,
    as_points,
    box_corners,
    box_mesh,
    clamp_margin,
    empty_points,
    grid_surface,
    positive,
    segment_nodes,
    spaced,
    vec3,
)

__all__ = ["DomainWalls", "box_lattice_shape", "fill_box"]


def box_lattice_shape(lo: ArrayLike3, hi: ArrayLike3, spacing: float) -> tuple[int, int, int]:
    """Particles per axis :func:`fill_box` puts in ``[lo, hi]``: floor(W / spacing), whole cells only."""
    lo_v = np.array(vec3(lo, "lo"))
    hi_v = np.array(vec3(hi, "hi"))
    s = positive(spacing, "spacing")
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
    Returns ``(n, 3)`` float64, x index slowest, z index fastest.
    """
    n = box_lattice_shape(lo, hi, spacing)
    lo_v, s = np.array(vec3(lo, "lo")), float(spacing)
    axes = [lo_v[a] + s * (np.arange(n[a]) + 0.5) for a in range(3)]
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.reshape(-1) for g in grid], axis=1).astype(np.float64)


@dataclass(frozen=True)
class DomainWalls(Shape):
    """The container box ``[lo, hi]`` holding the fluid; walls sampled from outside.

    ``open_top`` leaves out the ``+y`` face (``y`` is up). A ``periodic`` axis has no walls on
    its faces and the other walls tile periodically along it (positions
    ``lo + spacing * (k + 0.5)``), so its length must be a multiple of the sampling spacing.
    Wall layer ``l`` of ``layers`` lies ``l * spacing`` outside the face planes (layer 0 on them).
    """

    lo: Vec3
    hi: Vec3
    open_top: bool = False
    periodic: tuple[bool, bool, bool] = (False, False, False)
    layers: int = 1

    def __post_init__(self) -> None:
        lo, hi = box_corners(self.lo, self.hi, "DomainWalls")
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

        GeometryError if a periodic length is not an integer multiple of ``spacing``.
        """
        s = positive(spacing, "spacing")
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
        s = positive(spacing, "spacing")
        nper = self.periodic_count(s)
        faces = self._faces()
        if not faces:
            return empty_points()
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
                coords.append(segment_nodes(l_a, h_a, s))
            blocks.append(grid_surface(coords, faces))
        return spaced(np.concatenate(blocks), s)

    def contains(self, points: ArrayLike3, margin: float = 0.0) -> np.ndarray:
        """Points inside the domain box (the fluid region).

        With ``margin > 0`` a point must also be at least ``margin`` away from
        every wall (periodic faces and the open top are not walls). Periodic
        axes use the half-open interval ``[lo, hi)``.
        """
        p = as_points(points)
        mg = clamp_margin(margin)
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
        return box_mesh(np.array(self.lo), np.array(self.hi), self._faces())

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.lo), np.array(self.hi)
