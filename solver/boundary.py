"""Boundary particles (Akinci et al. 2012): domain walls and obstacles, their volumes psi_b, and the
fluid-to-boundary neighbour lists.

Walls are :data:`~solver.model.WALL_LAYERS` lattice layers, the first half a spacing outside each
closed, non-periodic face (so the fluid-wall distance is one spacing); outflow faces get none.
Analytic obstacles get their surface and, where the solid is thick enough, a second layer one
spacing inside (one layer let fast particles into a 2-spacing box and a small mesh cube); meshes
keep one layer. Obstacles: psi_b = scale rho0 / sum_k W_bk over the boundary particles (Akinci's volume,
scaled so a wall at rest gives the lattice density, :func:`~solver.model.wall_psi_scale`). Domain walls
(``boundary.wall_volume = "lattice"``, the default): psi_b = m, the fluid particle's mass, since the walls
continue the fluid's rest lattice; on a flat wall that is Akinci's scaled value, and in a tank's corner, where
Akinci's is 13 % off, it gives the corner's fluid particle the interior's lattice.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from . import geometry
from .density import compute_boundary_psi
from .health import SimulationError
from .kernels import sph_w
from .model import WALL_LAYERS, SphParams
from .neighbors import NeighborList, NeighborSearch, pair_vector
from .passes import range_safe


@range_safe
@wp.kernel
def mark_listed(bnd: NeighborList, listed: wp.array(dtype=wp.int32)):
    """listed[b] = 1 for every boundary particle b in fluid particle i's list (the walls whose p_b and u_b a fluid particle
    reads; the rest need no wall -> fluid list). Several particles may store the same 1: no atomic needed."""
    i = wp.tid()
    k = int(0)
    k_end = bnd.count[i]
    while k < k_end:
        listed[bnd.index[i, k]] = 1
        k += 1


@range_safe
@wp.kernel
def wall_pressure(
    bx: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    pressure: wp.array(dtype=float),
    fluid_of_wall: NeighborList,
    p: SphParams,
    clamp_negative: int,
    bpressure: wp.array(dtype=float),
):
    """Adami et al. (2012), Eq. 27 there, walls at rest: p_b = (sum_f p_f W_bf + g . sum_f rho_f (x_b - x_f) W_bf) / sum_f W_bf
    over the fluid neighbours f of wall particle b (0 where it has none; >= 0 where pressures are clamped)."""
    b = wp.tid()
    xb = bx[b]
    weight = float(0.0)
    ps = float(0.0)
    hydro = wp.vec3(0.0)
    k = int(0)
    k_end = fluid_of_wall.count[b]
    while k < k_end:
        f = fluid_of_wall.index[b, k]
        d = pair_vector(xb, x[f], p)
        w = sph_w(wp.length(d), p.support, p.kernel)
        weight += w
        ps += pressure[f] * w
        hydro += (rho[f] * w) * d
        k += 1
    pb = float(0.0)
    if weight > 0.0:
        pb = (ps + wp.dot(p.gravity, hydro)) / weight
    if clamp_negative != 0:
        pb = wp.max(pb, 0.0)
    bpressure[b] = pb


@range_safe
@wp.kernel
def wall_velocity(
    bx: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    u: wp.array(dtype=wp.vec3),
    fluid_of_wall: NeighborList,
    p: SphParams,
    bvelocity: wp.array(dtype=wp.vec3),
):
    """Adami et al. (2012) no-slip, walls at rest: u_b = 2 u_w - (sum_f u_f W_bf) / sum_f W_bf with u_w = 0, so the
    velocity interpolated across the wall face vanishes there (0 where b has no fluid neighbour)."""
    b = wp.tid()
    xb = bx[b]
    weight = float(0.0)
    us = wp.vec3(0.0)
    k = int(0)
    k_end = fluid_of_wall.count[b]
    while k < k_end:
        f = fluid_of_wall.index[b, k]
        w = sph_w(wp.length(pair_vector(xb, x[f], p)), p.support, p.kernel)
        weight += w
        us += w * u[f]
        k += 1
    ub = wp.vec3(0.0)
    if weight > 0.0:
        ub = -us / weight
    bvelocity[b] = ub


def obstacle_shapes(scene) -> list:
    """The scene's obstacles as geometry shapes (meshes read from their files)."""
    shapes = []
    for ob in scene.obstacles:
        if ob.shape == "box":
            shapes.append(geometry.Box(ob.lo, ob.hi))
        elif ob.shape == "sphere":
            shapes.append(geometry.Sphere(ob.center, ob.radius))
        elif ob.shape == "cylinder":
            shapes.append(geometry.Cylinder(ob.base, ob.axis, ob.radius, ob.height))
        else:
            shapes.append(geometry.TriangleMesh.from_file(scene.obstacle_path(ob), scale=ob.scale, translate=ob.translate))
    return shapes


def inner_layer(shape, spacing: float):
    """The same solid shrunk by one spacing (the second boundary layer of analytic obstacles), or None when too thin."""
    d = spacing
    if isinstance(shape, geometry.Box):
        lo, hi = np.asarray(shape.lo) + d, np.asarray(shape.hi) - d
        return geometry.Box(tuple(lo), tuple(hi)) if (hi - lo > 0.5 * d).all() else None
    if isinstance(shape, geometry.Sphere):
        return geometry.Sphere(shape.center, shape.radius - d) if shape.radius > 1.5 * d else None
    if isinstance(shape, geometry.Cylinder):
        if shape.radius > 1.5 * d and shape.height > 2.5 * d:
            axis = np.asarray(shape.axis, dtype=float)
            axis = axis / np.linalg.norm(axis)
            return geometry.Cylinder(tuple(np.asarray(shape.base_center) + d * axis), tuple(axis), shape.radius - d, shape.height - 2 * d)
        return None
    return None


def sample_boundary(scene, shapes, spacing: float) -> tuple[np.ndarray, int]:
    """Boundary particle positions (float64, (n, 3)): the domain walls, then each obstacle's layers; and how many of
    them are domain walls."""
    d = spacing
    parts = []
    if scene.domain.walls:
        periodic = scene.domain.periodic_mask()
        # wall layer half a spacing outside each non-periodic face: fluid-wall distance = d
        lo = tuple(l if per else l - 0.5 * d for l, per in zip(scene.domain.lo, periodic))
        hi = tuple(h if per else h + 0.5 * d for h, per in zip(scene.domain.hi, periodic))
        walls = geometry.DomainWalls(lo, hi, open_top=scene.domain.open_top, periodic=periodic, layers=WALL_LAYERS)
        pts = walls.sample_surface(d)
        open_lo, open_hi = scene.domain.open_mask()
        keep = np.ones(len(pts), dtype=bool)
        for a in range(3):  # outflow faces: no wall particles beyond the face plane
            if open_lo[a]:
                keep &= pts[:, a] > scene.domain.lo[a] - 0.25 * d
            if open_hi[a]:
                keep &= pts[:, a] < scene.domain.hi[a] + 0.25 * d
        parts.append(pts[keep])
    walls = int(sum(len(p) for p in parts))
    for shape in shapes:
        parts.append(shape.sample_surface(d))
        inner = inner_layer(shape, d)
        if inner is not None:
            parts.append(inner.sample_surface(d))
    parts = [p for p in parts if len(p)]
    return (np.concatenate(parts) if parts else np.zeros((0, 3))), walls


def needs_wall_pressure(scene) -> bool:
    """The wall term carries Adami's extrapolated p_b (``boundary.pressure``, "auto" resolved for the scene's solver)."""
    return scene.boundary.wall_pressure(scene.solver) == "adami"


def needs_wall_velocity(scene) -> bool:
    """The wall friction uses extrapolated wall velocities (a wall pass each time the viscosity is computed)."""
    return scene.boundary.viscosity > 0.0 and scene.boundary.wall_velocity == "extrapolated"


def needs_wall_lists(scene) -> bool:
    """Either extrapolation needs the wall -> fluid lists."""
    return needs_wall_pressure(scene) or needs_wall_velocity(scene)


class Boundary:
    """The boundary particles of one run: host positions, device positions and psi_b, and the fluid->boundary lists.

    Build it in two steps: ``Boundary(scene, model)`` samples on the host (the memory pre-check needs the
    count before anything is allocated), :meth:`allocate` puts it on the device and computes psi_b.
    """

    def __init__(self, scene, model):
        self.scene = scene
        self.model = model
        self.shapes = obstacle_shapes(scene)
        self.points, self.wall_count = sample_boundary(scene, self.shapes, model.spacing)  # float64 host copy; walls first
        self.x = self.psi = self.search = None
        self.extrapolates_pressure = needs_wall_pressure(scene)
        self.extrapolates_velocity = needs_wall_velocity(scene)
        self.pressure = self.velocity = self.wall_search = None
        self.listed = None  # 1 for the wall particles some fluid particle lists (the wall -> fluid lists are built for those)

    @property
    def count(self) -> int:
        return int(len(self.points))

    @property
    def present(self) -> bool:
        return self.count > 0

    @staticmethod
    def bytes_for(count: int, model) -> int:
        """Device bytes: positions, psi, the boundary-boundary lists of the psi set-up (transient, counted); the
        fluid->boundary lists are counted with the fluid's neighbour lists."""
        return count * (12 + 4 + 4 + 4 + model.boundary_self_capacity * 4)

    @staticmethod
    def bytes_for_extrapolation(count: int, model, scene) -> int:
        """Device bytes of the wall -> fluid lists that ``boundary.pressure = "adami"`` and the extrapolated wall velocity need (0 otherwise)."""
        return count * (4 + 4 + 4 * model.neighbor_capacity) if needs_wall_lists(scene) else 0  # count, listed flag, index

    def allocate(self, device, params, *, fluid_capacity: int, periodic: bool, cells_per_radius: int, layout, domain) -> None:
        """Device arrays, the boundary grid and psi_b (Akinci et al. 2012); the lists are filled by :meth:`query`."""
        m = self.model
        nb = max(self.count, 1)
        pts = self.points.astype(np.float32) if self.present else np.zeros((1, 3), np.float32)
        self.x = wp.array(pts, dtype=wp.vec3, device=device)
        self.psi = wp.zeros(nb, dtype=float, device=device)
        self.pressure = wp.zeros(nb, dtype=float, device=device)  # p_b: stays 0 with Akinci's wall term
        self.velocity = wp.zeros(nb, dtype=wp.vec3, device=device)  # u_b: stays 0 unless extrapolated
        bounds = (self.points.min(axis=0), self.points.max(axis=0)) if self.present else domain
        self.search = NeighborSearch(capacity=fluid_capacity, max_neighbors=m.neighbor_capacity, radius=m.support, periodic=periodic,
                                     device=device, bounds=bounds, source_capacity=nb, cells_per_radius=cells_per_radius, layout=layout)
        if self.present:
            self._init_psi(device, params, periodic)
        else:
            self.search.lists.count.zero_()

    def _init_psi(self, device, params, periodic: bool) -> None:
        nb = self.count
        self.search.build_grid(self.x)  # built once: the boundary does not move
        self.search.freeze_occupancy()  # so fluid particles out of every wall's reach skip the walk
        self_search = NeighborSearch(capacity=nb, max_neighbors=self.model.boundary_self_capacity, radius=self.model.support,
                                     periodic=periodic, device=device, grid=self.search.grid, layout=self.search.layout)
        self_search.query(self.x, self.x, nb, params)
        wp.launch(compute_boundary_psi, dim=nb, inputs=[self.x, self_search.lists, params, self.psi], device=device)
        if int(self_search.overflow.numpy()[0]) > 0:
            raise SimulationError("boundary particles are sampled too densely (neighbour list overflow); check obstacle sizes against the spacing")
        if self.scene.boundary.wall_volume == "lattice" and self.wall_count:
            self.psi[: self.wall_count].fill_(float(self.model.mass))  # the walls continue the fluid's rest lattice

    @property
    def lists(self):
        """Fluid -> boundary neighbour lists (NeighborList)."""
        return self.search.lists

    @property
    def overflow_flags(self) -> list:
        """The overflow flags of this boundary's lists (fluid -> boundary; wall -> fluid where built): one per search, so a
        fitted search that grows clears only its own (NeighborSearch.fit)."""
        return [self.search.overflow] + ([self.wall_search.overflow] if self.wall_search is not None else [])

    def query(self, fluid_x, n: int, params, block_dim: int) -> None:
        """Fill the fluid -> boundary lists for the first ``n`` fluid particles (nothing without boundary particles), then
        the wall -> fluid lists of the wall particles those lists name: a wall particle no fluid particle lists has none
        of its p_b or u_b read, so its list is left empty (in a dam break most of the tank's wall particles)."""
        if self.present:
            self.search.query(self.x, fluid_x, n, params, block_dim)
            if self.wall_search is not None and n:
                self.listed.zero_()
                self.search.launch(mark_listed, n, [self.search.lists, self.listed])
                self.wall_search.query(fluid_x, self.x, self.count, params, block_dim, active=self.listed)

    def fit_lists(self, n: int) -> None:
        """Size the fluid -> boundary lists (of the first ``n`` fluid particles) and the wall -> fluid lists to their
        contents, growing on demand from then on (:meth:`NeighborSearch.fit`; the CPU's host loop)."""
        if self.present:
            self.search.fit(n)
            if self.wall_search is not None:
                self.wall_search.fit(self.count)

    def share_fluid_grid(self, fluid_search: NeighborSearch, params, *, periodic: bool) -> None:
        """With ``boundary.pressure = "adami"`` or the extrapolated wall velocity: the wall -> fluid lists, over the fluid's own cell grid."""
        if not (needs_wall_lists(self.scene) and self.present):
            return
        self.wall_search = NeighborSearch(capacity=self.count, max_neighbors=self.model.neighbor_capacity, radius=self.model.support,
                                          periodic=periodic, device=self.x.device, grid=fluid_search.grid, layout=fluid_search.layout)
        self.wall_search.lists.count.zero_()
        self.listed = wp.zeros(self.count, dtype=wp.int32, device=self.x.device)

    def update_pressure(self, launch, fluid_x, rho, pressure, params, clamp_negative: bool) -> None:
        """p_b of every wall particle from its fluid neighbours (:func:`wall_pressure`); nothing with Akinci's term."""
        if self.extrapolates_pressure and self.wall_search is not None:
            launch(wall_pressure, self.count, [self.x, fluid_x, rho, pressure, self.wall_search.lists, params, 1 if clamp_negative else 0, self.pressure])

    def update_velocity(self, launch, fluid_x, fluid_u, params) -> None:
        """u_b of every wall particle from its fluid neighbours' velocities ``fluid_u`` (:func:`wall_velocity`); nothing unless extrapolated."""
        if self.extrapolates_velocity and self.wall_search is not None:
            launch(wall_velocity, self.count, [self.x, fluid_x, fluid_u, self.wall_search.lists, params, self.velocity])

    def obstacle_meshes(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """(name, points, triangles) surfaces of the obstacles, for output beside the series."""
        out = []
        for i, (ob, shape) in enumerate(zip(self.scene.obstacles, self.shapes)):
            pts, tris = shape.surface_mesh(48)
            out.append((ob.name or f"obstacle_{i}_{ob.shape}", np.asarray(pts), np.asarray(tris)))
        return out

    def sha256(self) -> bytes:
        """Digest of the boundary positions (checkpoints refuse another boundary)."""
        import hashlib

        return hashlib.sha256(np.ascontiguousarray(self.points, dtype=np.float64).tobytes()).digest()
