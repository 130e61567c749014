"""Per-run constants shared by every pass: the :class:`SphParams` device struct and its host twin.

Everything here is fixed once the scene is built (spacing, support radius,
particle mass, rest density, viscosity coefficients, domain and periodicity).
Time-varying values live in :mod:`turbsph.solver.state`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from .kernels import KERNEL_IDS, lattice_offsets, shear_viscosity_moment, sph_grad_w_np, sph_w_np
from .scene import Scene

WALL_LAYERS = 2  # lattice layers sampled for the domain walls
FLUID_NEIGHBORS_AT_2D = 96  # list capacity per particle at H = 2d (33 on the rest lattice)
BOUNDARY_SELF_NEIGHBORS_AT_2D = 128  # boundary-boundary lists (psi_b), denser surface sampling


def list_capacity(support_factor: float, at_2d: int = FLUID_NEIGHBORS_AT_2D) -> int:
    """Neighbour-list capacity for support H = support_factor x spacing (scales with (H / 2d)^3)."""
    return int(at_2d * (support_factor / 2.0) ** 3)


@wp.struct
class SphParams:
    """Constants every SPH pass reads (one kernel argument instead of ten)."""

    support: float  # kernel support radius H [m]
    spacing: float  # particle spacing d [m]
    mass: float  # fluid particle mass m [kg]
    rest_density: float  # rho0 [kg/m^3]
    viscosity: float  # nu / the rest lattice's shear moment [m^2/s] (Morris et al. 1997, forces.py: nu in shear on the lattice)
    boundary_viscosity: float  # wall friction nu_wall / the same moment [m^2/s]
    gravity: wp.vec3  # [m/s^2]
    domain_lo: wp.vec3  # [m]
    domain_hi: wp.vec3  # [m]
    domain_size: wp.vec3  # [m]
    periodic: wp.vec3  # 1 on periodic axes, 0 elsewhere
    escape_margin: float  # distance beyond a wall face counted as "left the domain" [m]
    wall_net_depth: float  # depth beyond a closed face (the first wall layer) where the drift's net stops a particle [m]
    open_lo: wp.vec3  # 1 where the lower face of an axis is an outflow
    open_hi: wp.vec3  # 1 where the upper face of an axis is an outflow
    boundary_psi_scale: float  # calibration of Akinci's psi for a single wall layer (see Model)
    tensile_coeff: float  # Monaghan (2000) artificial-pressure factor eps for negative pressures
    tensile_w_ref: float  # W(d), the kernel at one particle spacing [1/m^3]
    kernel: int  # the SPH kernel (solver/kernels.py KERNEL_IDS: 0 cubic spline, 1 Wendland C2)
    gradient_scale: float  # 1 / M, the rest lattice's gradient moment: every pressure force (PCISPH's predictor, DFSPH's alpha), WCSPH's continuity rate and the SSV's div tau and curl u' exact for linear fields on the rest lattice


@dataclass(frozen=True)
class Model:
    """Host view of the run's constants (float64), and the device struct built from them."""

    spacing: float
    support: float
    rest_density: float
    mass: float
    lattice_density: float  # sum_j W_ij on the full rest lattice, per unit mass [1/m^3]
    pcisph_delta_dt2: float  # PCISPH delta * dt^2 (Solenthaler & Pajarola 2009) [Pa s^2 m^3/kg]
    tensile_coeff: float
    boundary_psi_scale: float  # psi = scale * rho0 / sum_k W_bk, see wall_psi_scale()
    viscosity: float
    boundary_viscosity: float
    gravity: tuple
    domain_lo: tuple
    domain_hi: tuple
    periodic: tuple
    open_lo: tuple = (False, False, False)
    open_hi: tuple = (False, False, False)
    walls: bool = True  # the box's non-periodic faces are sampled as wall particles (domain.walls)
    support_factor: float = 2.0  # H / d
    kernel: str = "wendland_c2"  # particles.kernel
    gradient_moment: float = 1.0  # M = -sum_j V_j (x_j - x_i)_y (grad W)_y on the rest lattice (1.020 cubic, 0.950 Wendland at H = 2d)
    viscosity_moment: float = 1.0  # the bare SPH viscosity's share of nu in shear on the rest lattice (kernels.shear_viscosity_moment)
    surface_deficit: float = 0.0  # 1 - (sum over the half lattice y <= 0) / (the full sum): the summed density's shortfall on a flat free surface (0.124 Wendland at H = 2d)

    @property
    def max_surface_offset(self) -> float:
        """The surface-carried density's largest offset [kg/m^3]: twice a flat free surface's shortfall (solver/density.py)."""
        return 2.0 * self.surface_deficit * self.rest_density

    @property
    def gradient_scale(self) -> float:
        """1 / M, the pressure solvers' normalisation (every solver)."""
        return 1.0 / self.gradient_moment

    @staticmethod
    def from_scene(scene: Scene) -> "Model":
        d = scene.particles.spacing
        H = scene.particles.support_radius
        rho0 = scene.fluid.rest_density
        kernel = scene.particles.kernel
        offsets = lattice_offsets(d, H)
        wsum = float(sph_w_np(np.linalg.norm(offsets, axis=1), H, kernel).sum())
        mass = rho0 / wsum  # an interior lattice particle has exactly rho0
        grads = sph_grad_w_np(offsets, H, kernel)
        moment = float(-(offsets[:, 1] * grads[:, 1]).sum() / wsum)
        half = offsets[:, 1] <= 1e-9 * d
        deficit = 1.0 - float(sph_w_np(np.linalg.norm(offsets[half], axis=1), H, kernel).sum()) / wsum
        sum_grad = grads.sum(axis=0)
        sum_grad_sq = float((grads * grads).sum())
        # PCISPH's predicted density response to a pressure, through the pressure force as the solver applies it (x 1/M)
        denom = 2.0 * (mass / rho0) ** 2 * (float(sum_grad @ sum_grad) + sum_grad_sq) / moment
        return Model(
            spacing=d,
            support=H,
            rest_density=rho0,
            mass=mass,
            lattice_density=wsum,
            pcisph_delta_dt2=1.0 / denom,
            boundary_psi_scale=wall_psi_scale(d, H, WALL_LAYERS, kernel),
            tensile_coeff=scene.solver.wcsph.tensile_correction if scene.solver.method == "wcsph" else 0.0,
            viscosity=scene.fluid.viscosity,
            boundary_viscosity=scene.boundary.viscosity,
            gravity=tuple(scene.gravity),
            domain_lo=tuple(scene.domain.lo),
            domain_hi=tuple(scene.domain.hi),
            periodic=scene.domain.periodic_mask(),
            open_lo=scene.domain.open_mask()[0],
            open_hi=scene.domain.open_mask()[1],
            walls=scene.domain.walls,
            support_factor=scene.particles.support_factor,
            kernel=kernel,
            gradient_moment=moment,
            viscosity_moment=shear_viscosity_moment(d, H, kernel),
            surface_deficit=deficit,
        )

    def params(self) -> SphParams:
        p = SphParams()
        p.support = self.support
        p.spacing = self.spacing
        p.mass = self.mass
        p.rest_density = self.rest_density
        p.viscosity = self.viscosity / self.viscosity_moment  # nu in shear on the rest lattice
        p.boundary_viscosity = self.boundary_viscosity / self.viscosity_moment
        p.gravity = wp.vec3(*self.gravity)
        p.domain_lo = wp.vec3(*self.domain_lo)
        p.domain_hi = wp.vec3(*self.domain_hi)
        p.domain_size = wp.vec3(*(h - l for h, l in zip(self.domain_hi, self.domain_lo)))
        p.periodic = wp.vec3(*(1.0 if f else 0.0 for f in self.periodic))
        p.escape_margin = 2.0 * self.support
        # the first wall layer; without walls no net (nothing is there to hold the fluid: beyond the margin it left)
        p.wall_net_depth = 0.5 * self.spacing if self.walls else 2.0 * p.escape_margin
        p.open_lo = wp.vec3(*(1.0 if f else 0.0 for f in self.open_lo))
        p.open_hi = wp.vec3(*(1.0 if f else 0.0 for f in self.open_hi))
        p.boundary_psi_scale = self.boundary_psi_scale
        p.tensile_coeff = self.tensile_coeff
        p.tensile_w_ref = float(sph_w_np(np.array([self.spacing]), self.support, self.kernel)[0])
        p.kernel = KERNEL_IDS[self.kernel]
        p.gradient_scale = self.gradient_scale
        return p

    @property
    def particle_volume(self) -> float:
        return self.mass / self.rest_density

    @property
    def neighbor_capacity(self) -> int:
        """Fluid-fluid (and fluid-boundary) neighbour-list capacity per particle at this support."""
        return list_capacity(self.support_factor)

    @property
    def boundary_self_capacity(self) -> int:
        """Boundary-boundary neighbour-list capacity (psi_b), denser surface sampling."""
        return list_capacity(self.support_factor, BOUNDARY_SELF_NEIGHBORS_AT_2D)


def expected_max_speed(scene: Scene) -> float:
    """A speed scale for WCSPH's sound speed: free fall from the highest fluid, or the initial speed [m/s]."""
    g = math.sqrt(sum(c * c for c in scene.gravity))
    up = [-c / g for c in scene.gravity] if g > 0 else [0.0, 1.0, 0.0]
    lo = scene.domain.lo
    height = 0.0
    speed = 0.0
    for blk in scene.fluid_blocks:
        top = max(sum(u * (c - l) for u, c, l in zip(up, corner, lo)) for corner in (blk.lo, blk.hi))
        height = max(height, top)
        speed = max(speed, math.sqrt(sum(v * v for v in blk.velocity)))
    if scene.initial_flow is not None:
        speed = max(speed, abs(scene.initial_flow.amplitude))
    for em in scene.emitters:
        top = sum(u * (c - l) for u, c, l in zip(up, em.center, lo)) + em.radius
        height = max(height, top)
        speed = max(speed, em.speed)
    return max(math.sqrt(2.0 * g * height + speed * speed), 1e-3)


def wall_psi_scale(spacing: float, support: float, layers: int = 2, kernel: str = "cubic_spline") -> float:
    """Scale for Akinci's boundary volumes so that a fluid lattice at rest next to a flat wall has rho0.

    Akinci et al. (2012) set psi_b = rho0 / sum_k W_bk over the wall's own
    particles. With our walls (``layers`` lattice layers, the first one spacing d
    from the first fluid layer) and the cubic spline at H = 2d, a resting
    lattice particle at the wall would see more than rho0 (the wall stands in
    for the missing half space too strongly), which WCSPH turns into a pressure
    spike at t = 0. The factor (missing half-space density / wall contribution,
    both from lattice sums) removes that mismatch.
    """
    n = int(np.ceil(support / spacing)) + 1
    r = np.arange(-n, n + 1) * spacing
    plane_xy = np.stack(np.meshgrid(r, r, indexing="ij"), -1).reshape(-1, 2)
    r2 = (plane_xy**2).sum(axis=1)

    def plane(z: float) -> float:
        return float(sph_w_np(np.sqrt(r2 + z * z), support, kernel).sum())

    full = sum(plane(k * spacing) for k in range(-n, n + 1))
    missing = sum(plane(k * spacing) for k in range(1, n + 1)) / full
    wall = 0.0
    for layer in range(layers):
        own = sum(plane(abs(layer - other) * spacing) for other in range(layers))
        wall += plane((1 + layer) * spacing) / own
    return missing / wall
