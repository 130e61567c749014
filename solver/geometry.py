"""Boundary sampling and shape tests for Akinci et al. (2012) boundary particles: the public API.

Pure numpy (plus meshio for reading mesh files). All lengths are SI metres, every returned
coordinate array is float64 with shape ``(n, 3)``. The ``y`` axis is up (gravity along ``-y``).

Every shape has the same interface (see :class:`Shape`):

* ``sample_surface(spacing)`` -- boundary particles on the surface, roughly one per
  ``spacing**2`` of area, nearest-neighbour distances close to ``spacing``, no two closer
  than ``0.5 * spacing``, edges and corners included.
* ``contains(points, margin=0.0)`` -- boolean mask of points inside the solid, or within
  ``margin`` of it from outside when ``margin > 0``.
* ``surface_mesh(resolution)`` -- ``(points, triangles)`` for visualization.
* ``bounds()`` -- axis-aligned bounding box ``(lo, hi)``.

The code lives in :mod:`turbsph.solver.shapes` (interface, :class:`GeometryError`, Box, Sphere,
Cylinder), :mod:`turbsph.solver.mesh` (TriangleMesh), :mod:`turbsph.solver.walls` (DomainWalls, the fluid
lattice :func:`fill_box` and its size :func:`box_lattice_shape`) and :mod:`turbsph.solver.point_sets`
(cell-hash pair search and greedy thinning); import it from here.
"""

from __future__ import annotations

from .mesh import TriangleMesh
from .shapes import ArrayLike3, Box, Cylinder, GeometryError, Shape, Sphere, Vec3
from .walls import DomainWalls, box_lattice_shape, fill_box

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
    "Vec3",
    "ArrayLike3",
]
