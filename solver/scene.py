"""Scene files: TOML parsed into frozen, typed, documented dataclasses (SI units).

A scene is data. :func:`load_scene` reads a TOML file, applies ``--set``
overrides, refuses unknown keys, wrong types and impossible values (naming the
key's path and what was expected) and returns a :class:`Scene`. Nothing is
allocated and no kernel is compiled before a scene is valid.

Every field's docstring (the ``doc`` metadata) gives its unit and range; the
same text is what ``docs/scene_format.md`` documents.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, Optional, Union

import numpy as np

Vec3 = tuple[float, float, float]
Axis = Literal["x", "y", "z"]
AXES = ("x", "y", "z")


class SceneError(ValueError):
    """A scene is malformed; the message names the key path and the problem."""

    def __init__(self, path: str, message: str):
        self.path = path
        self.detail = message
        super().__init__(f"scene key '{path}': {message}" if path else message)


def _doc(text: str) -> dict:
    return {"doc": text}


def _check(cond: bool, key: str, message: str) -> None:
    if not cond:
        raise SceneError(key, message)


def _finite(value: float) -> bool:
    return math.isfinite(value)


# ----------------------------------------------------------------------------------------
# Scene blocks
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Domain:
    """The simulation box. Fluid lives inside; its walls are boundary particles."""

    lo: Vec3 = field(metadata=_doc("lower corner [m]"))
    hi: Vec3 = field(metadata=_doc("upper corner [m]; hi > lo on every axis"))
    periodic: tuple[Axis, ...] = field(
        default=(), metadata=_doc("axes that wrap around (no walls there), e.g. ['z'] for a thin 2D slab")
    )
    walls: bool = field(default=True, metadata=_doc("sample the box's non-periodic faces as walls"))
    open_top: bool = field(default=False, metadata=_doc("leave out the +y wall (same as open_faces = ['y+'])"))
    open_faces: tuple[Literal["x-", "x+", "y-", "y+", "z-", "z+"], ...] = field(
        default=(), metadata=_doc("faces with no wall: outflows; particles that cross one are removed at the next frame")
    )

    def __post_init__(self):
        for a in range(3):
            _check(self.hi[a] > self.lo[a], "hi", f"must exceed lo on axis {AXES[a]} ({self.hi[a]} <= {self.lo[a]})")
        _check(len(set(self.periodic)) == len(self.periodic), "periodic", "lists an axis twice")
        for face in self.open_faces:
            _check(face[0] not in self.periodic, "open_faces", f"face {face} lies on a periodic axis")

    @property
    def size(self) -> Vec3:
        return tuple(h - l for h, l in zip(self.hi, self.lo))  # type: ignore[return-value]

    def open_mask(self) -> tuple[tuple[bool, bool, bool], tuple[bool, bool, bool]]:
        """(open lower faces, open upper faces) per axis."""
        faces = set(self.open_faces) | ({"y+"} if self.open_top else set())
        return tuple(f"{a}-" in faces for a in AXES), tuple(f"{a}+" in faces for a in AXES)  # type: ignore[return-value]

    def periodic_mask(self) -> tuple[bool, bool, bool]:
        return tuple(ax in self.periodic for ax in AXES)  # type: ignore[return-value]


@dataclass(frozen=True)
class Particles:
    """Resolution of the discretisation."""

    spacing: float = field(metadata=_doc("initial particle spacing d [m], > 0"))
    capacity: int = field(default=0, metadata=_doc("particle slots to allocate; 0: the initial fluid plus everything the emitters can emit"))
    support_factor: float = field(
        default=2.0, metadata=_doc("kernel support radius H = support_factor * spacing; 1.5..3")
    )
    kernel: Literal["cubic_spline", "wendland_c2"] = field(
        default="wendland_c2",
        metadata=_doc("the SPH kernel W of every fluid pass (density, pressure, viscosity, walls, the normal and small scales' walks): wendland_c2 (Wendland 1995) or cubic_spline (Monaghan 2005): a lattice under pressure stays put with wendland_c2, it rearranges with the cubic spline, so still water moves (docs/method.md)"),
    )

    def __post_init__(self):
        _check(_finite(self.spacing) and self.spacing > 0, "spacing", f"must be a positive length in metres, got {self.spacing}")
        _check(self.spacing >= 1e-5, "spacing", f"must be at least 1e-5 m (10 micrometres), got {self.spacing}")
        _check(1.5 <= self.support_factor <= 3.0, "support_factor", f"must be in [1.5, 3], got {self.support_factor}")
        _check(0 <= self.capacity <= 2**31 - 1, "capacity", f"must be in [0, 2^31), got {self.capacity}")

    @property
    def support_radius(self) -> float:
        return self.support_factor * self.spacing


@dataclass(frozen=True)
class Fluid:
    """Material of the fluid."""

    rest_density: float = field(default=1000.0, metadata=_doc("rest density rho0 [kg/m^3], > 0"))
    viscosity: float = field(default=1.0e-6, metadata=_doc("kinematic viscosity nu [m^2/s], >= 0"))

    def __post_init__(self):
        _check(self.rest_density > 0 and _finite(self.rest_density), "rest_density", f"must be positive, got {self.rest_density}")
        _check(self.viscosity >= 0 and _finite(self.viscosity), "viscosity", f"must be >= 0, got {self.viscosity}")


@dataclass(frozen=True)
class FluidBlock:
    """A box filled with fluid particles on a regular lattice at the scene's spacing."""

    lo: Vec3 = field(metadata=_doc("lower corner [m]"))
    hi: Vec3 = field(metadata=_doc("upper corner [m]"))
    velocity: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=_doc("initial velocity [m/s]"))

    def __post_init__(self):
        for a in range(3):
            _check(self.hi[a] > self.lo[a], "hi", f"must exceed lo on axis {AXES[a]}")


@dataclass(frozen=True)
class Emitter:
    """A disk (cylinder) source: lattice layers of particles shot along its axis (Section 5's water stream)."""

    center: Vec3 = field(metadata=_doc("centre of the emitting disk [m]"))
    direction: Vec3 = field(metadata=_doc("emission direction (normalised); the disk is normal to it"))
    radius: float = field(metadata=_doc("disk radius [m], >= one spacing"))
    speed: float = field(metadata=_doc("emission speed [m/s], > 0; the rate is speed x disk area / spacing^3 particles/s"))
    start: float = field(default=0.0, metadata=_doc("emission start time [s]"))
    stop: float = field(default=1.0e9, metadata=_doc("emission stop time [s]"))

    def __post_init__(self):
        n = math.sqrt(sum(c * c for c in self.direction))
        _check(n > 0, "direction", "must be a non-zero vector")
        _check(self.radius > 0, "radius", f"must be positive, got {self.radius}")
        _check(self.speed > 0, "speed", f"must be positive, got {self.speed}")
        _check(self.stop > self.start >= 0, "stop", "must exceed start (and start >= 0)")

    @property
    def unit_direction(self) -> Vec3:
        n = math.sqrt(sum(c * c for c in self.direction))
        return tuple(c / n for c in self.direction)  # type: ignore[return-value]


@dataclass(frozen=True)
class InitialFlow:
    """An analytic initial velocity field laid over the fluid blocks."""

    kind: Literal["taylor_green_2d", "taylor_green_3d"] = field(
        metadata=_doc(
            "'taylor_green_2d': u=-U cos(kx')sin(ky'), v=U sin(kx')cos(ky') with x' = x - domain.lo; "
            "'taylor_green_3d': u=U sin(kx)cos(ky)cos(kz), v=-U cos(kx)sin(ky)cos(kz), w=0 (absolute x; HiOCFD C3.5)"
        )
    )
    amplitude: float = field(default=1.0, metadata=_doc("U [m/s]"))
    wavelength: float = field(default=1.0, metadata=_doc("L [m], k = 2 pi / L"))

    def __post_init__(self):
        _check(self.wavelength > 0, "wavelength", "must be positive")


@dataclass(frozen=True)
class WCSPHSettings:
    """Weakly compressible SPH (Becker & Teschner 2007): Tait equation of state."""

    speed_of_sound: Optional[float] = field(
        default=None,
        metadata=_doc("c [m/s]; default 10x the largest expected speed (sqrt(2 g H) of the highest fluid, or the initial speed)"),
    )
    exponent: float = field(default=7.0, metadata=_doc("Tait exponent gamma, 1..7"))
    background_pressure: float = field(default=0.0, metadata=_doc("pressure added everywhere [Pa], >= 0"))
    clamp_negative_pressure: bool = field(default=True, metadata=_doc("p = max(p, 0): needed at free surfaces"))
    tensile_correction: float = field(
        default=0.2, metadata=_doc("Monaghan (2000) artificial pressure eps where p < 0 (acts only without clamping); 0..0.5")
    )
    density: Literal["continuity", "summation"] = field(
        default="continuity",
        metadata=_doc("continuity: the density carried by the continuity equation from a hydrostatic start (Tait), with density diffusion; summation: rho = sum m W, recomputed every step (deficient at free surfaces, no diffusion)"),
    )
    rate_gradient: Literal["renormalised", "lattice"] = field(
        default="renormalised",
        metadata=_doc("with density = continuity: renormalised divides the rate's kernel gradient by each particle's moment A_i = -sum V_j grad W_ij (x) x_ij away from walls (exact for linear velocities on any arrangement; a solenoidal flow adds no density), lattice by the rest lattice's scalar M everywhere (docs/method.md)"),
    )
    density_diffusion: Optional[float] = field(
        default=None,
        metadata=_doc("delta of the delta-SPH density diffusion with the hydrostatic correction of Fourtakas et al. (2019), delta h c0 sum 2 (rho_ji - rho_ji^H) ...; default 0.1 with density = continuity; 0 = off; 0..1; only with density = continuity"),
    )

    def __post_init__(self):
        if self.density_diffusion is not None:
            _check(0.0 <= self.density_diffusion <= 1.0, "density_diffusion", f"must be in [0, 1], got {self.density_diffusion}")
            _check(self.density == "continuity" or self.density_diffusion == 0.0, "density_diffusion",
                   "acts on the continuity equation: set density = \"continuity\" or leave density_diffusion out")
        if self.speed_of_sound is not None:
            _check(self.speed_of_sound > 0, "speed_of_sound", f"must be positive, got {self.speed_of_sound}")
        _check(1.0 <= self.exponent <= 7.0, "exponent", f"must be in [1, 7], got {self.exponent}")
        _check(self.background_pressure >= 0, "background_pressure", "must be >= 0")
        _check(0.0 <= self.tensile_correction <= 0.5, "tensile_correction", f"must be in [0, 0.5], got {self.tensile_correction}")

    @property
    def diffusion(self) -> float:
        """The density-diffusion delta in effect (0 with summation density)."""
        if self.density != "continuity":
            return 0.0
        return 0.1 if self.density_diffusion is None else self.density_diffusion


@dataclass(frozen=True)
class PCISPHSettings:
    """Predictive-corrective incompressible SPH (Solenthaler & Pajarola 2009)."""

    max_density_error: float = field(
        default=0.01, metadata=_doc("target mean compression (rho*-rho0)/rho0 over compressed particles; 1e-4..0.1")
    )
    max_peak_density_error: float = field(
        default=0.05, metadata=_doc("and the largest single-particle compression must be below this (impacts of thin jets); >= max_density_error")
    )
    min_iterations: int = field(default=3, metadata=_doc("iterations always run, >= 1"))
    max_iterations: int = field(default=50, metadata=_doc("iteration cap, >= min_iterations"))
    clamp_negative_pressure: bool = field(default=True, metadata=_doc("p = max(p, 0): needed at free surfaces; false for periodic flows"))
    density: Literal["auto", "summation", "surface_carried"] = field(
        default="auto",
        metadata=_doc("the density the solve predicts from: summation (rho = sum m W; deficient at a free surface, where the top layer then carries no pressure and still water churns), surface_carried (the sum, but where a free surface cuts a particle's support the density it carried along its path from rho0: the top layer keeps its rest density, so squeezing it meets pressure and still water stays still; an emitted jet, whose support fills as it is emitted, would be pushed apart, and fluid beside obstacles counts as surface: refused with emitters and obstacles), or auto (surface_carried, or summation in a scene with emitters or obstacles); docs/method.md"),
    )

    def __post_init__(self):
        _check(1e-5 <= self.max_density_error <= 0.2, "max_density_error", f"must be in [1e-5, 0.2], got {self.max_density_error}")
        _check(self.max_peak_density_error >= self.max_density_error, "max_peak_density_error", "must be >= max_density_error")
        _check(self.min_iterations >= 1, "min_iterations", "must be >= 1")
        _check(self.max_iterations >= self.min_iterations, "max_iterations", "must be >= min_iterations")


@dataclass(frozen=True)
class DFSPHSettings:
    """Divergence-free SPH (Bender & Koschier 2015, 2017): a divergence solve and a constant-density solve per step."""

    max_density_error: float = field(
        default=0.0005, metadata=_doc("target mean compression of the predicted density, a fraction of rho0; 1e-5..0.1 (0.05 % with the "
                                      "Chebyshev semi-iteration costs what 0.1 % cost plain Jacobi, with a quarter of the still tank's pressure error)")
    )
    max_divergence_error: float = field(
        default=0.001, metadata=_doc("target mean compression rate of the divergence solve, a fraction of rho0 per time step; 1e-5..0.1")
    )
    divergence_solve: bool = field(default=True, metadata=_doc("run the divergence-free solve (Algorithm 2 of Bender & Koschier 2017)"))
    density: Literal["auto", "summation", "surface_carried"] = field(
        default="auto",
        metadata=_doc("the density the solves start from: summation (rho = sum m W every step, Bender & Koschier; deficient at a free surface, where the top layer then carries no pressure and still water churns), surface_carried (the sum, but where a free surface cuts a particle's support the density it carried along its path from rho0: the top layer keeps its rest density, so squeezing it meets pressure and still water stays still; an emitted jet, whose support fills as it is emitted, would be pushed apart, and fluid beside obstacles counts as surface: refused with emitters and obstacles), or auto (surface_carried, or summation in a scene with emitters or obstacles); docs/method.md"),
    )
    min_iterations: int = field(default=2, metadata=_doc("density-solve iterations always run, >= 1"))
    max_iterations: int = field(default=100, metadata=_doc("iteration cap of each solve, >= min_iterations"))
    chebyshev: float = field(
        default=0.9,
        metadata=_doc("rho of the Chebyshev semi-iteration over the Jacobi steps of both solves (Wang 2015), the assumed spectral radius "
                      "of the relaxed Jacobi step, in [0, 1); 0 = plain Jacobi (docs/method.md: stable on every shipped scene)"),
    )
    warm_start: float = field(
        default=0.0,
        metadata=_doc("share of the previous step's kappa each solve starts from where the particle is compressed (Bender & Koschier 2017, "
                      "Section 3.3; SPlisHSPlasH: 0.5); 0..1; 0.5 took the dam break's iterations from 4.0 to 2.4 a step and its time by 13 % "
                      "(docs/performance.md), but lets the water column of a narrow tank breathe and churn (still water at 150 mm/s, docs/method.md)"),
    )

    def __post_init__(self):
        _check(1e-5 <= self.max_density_error <= 0.1, "max_density_error", f"must be in [1e-5, 0.1], got {self.max_density_error}")
        _check(1e-5 <= self.max_divergence_error <= 0.1, "max_divergence_error", f"must be in [1e-5, 0.1], got {self.max_divergence_error}")
        _check(0.0 <= self.warm_start <= 1.0, "warm_start", f"must be in [0, 1], got {self.warm_start}")
        _check(0.0 <= self.chebyshev < 1.0, "chebyshev", f"must be in [0, 1), got {self.chebyshev}")
        _check(self.min_iterations >= 1, "min_iterations", "must be >= 1")
        _check(self.max_iterations >= self.min_iterations, "max_iterations", "must be >= min_iterations")


@dataclass(frozen=True)
class SolverSettings:
    """Pressure solver and time stepping."""

    method: Literal["wcsph", "pcisph", "dfsph"] = field(default="wcsph", metadata=_doc("pressure solver by name"))
    cfl: float = field(default=0.4, metadata=_doc("Courant number lambda in dt = lambda d / v; (0, 1]"))
    max_dt: float = field(default=2.0e-3, metadata=_doc("largest time step [s]"))
    min_dt: float = field(default=1.0e-7, metadata=_doc("a step below this stops the run as unstable [s]"))
    particle_shifting: float = field(
        default=0.0, metadata=_doc("particle-shifting coefficient (Lind et al. 2012), 0 = off; 0.01..0.1 for flows without a free surface (refused where the fluid blocks leave part of the domain empty or the scene has emitters)")
    )
    sort_every: int = field(
        default=1, metadata=_doc("reorder the particles by grid cell at the start of every n-th frame, for memory locality on the GPU; 0 = never")
    )
    grid_cells_per_support: int = field(
        default=1,
        metadata=_doc("cells per support radius H in the neighbour grid: 1 walks the fewest rows (fastest on the CPU), 2 or 3 load fewer candidates; the same neighbours, float sums differ only in rounding (neighbour order)"),
    )
    wcsph: WCSPHSettings = field(default_factory=WCSPHSettings, metadata=_doc("WCSPH settings"))
    pcisph: PCISPHSettings = field(default_factory=PCISPHSettings, metadata=_doc("PCISPH settings"))
    dfsph: DFSPHSettings = field(default_factory=DFSPHSettings, metadata=_doc("DFSPH settings"))

    def __post_init__(self):
        _check(0 < self.cfl <= 1.0, "cfl", f"must be in (0, 1], got {self.cfl}")
        _check(self.max_dt > 0, "max_dt", "must be positive")
        _check(0 < self.min_dt <= self.max_dt, "min_dt", "must be positive and <= max_dt")
        _check(self.sort_every >= 0, "sort_every", f"must be >= 0 (0: never sort), got {self.sort_every}")
        _check(self.grid_cells_per_support in (1, 2, 3), "grid_cells_per_support", f"must be 1, 2 or 3, got {self.grid_cells_per_support}")
        _check(0.0 <= self.particle_shifting <= 0.5, "particle_shifting", f"must be in [0, 0.5], got {self.particle_shifting}")


@dataclass(frozen=True)
class BoundarySettings:
    """Akinci et al. (2012) boundary particles."""

    viscosity: float = field(default=0.0, metadata=_doc("wall friction as a kinematic viscosity [m^2/s], >= 0 (0: free slip; the fluid's viscosity: no slip)"))
    pressure: Literal["auto", "akinci", "adami"] = field(
        default="auto",
        metadata=_doc("wall pressure in the pressure force: akinci (the fluid particle's own p_i only, energy-consistent), adami (p_b extrapolated from the wall particle's fluid neighbours with the hydrostatic term, Adami et al. 2012; WCSPH, PCISPH and DFSPH's density solve), or auto: adami with PCISPH (with akinci a wall-side particle's own pressure cannot push it off the wall, and PCISPH's pressure at corners runs away at fine spacing), with DFSPH (with akinci its density solve leaves every other layer of a still tank without pressure) and with WCSPH on the continuity density (akinci lets particles through the floor of a still tank), akinci with WCSPH on the density summation (docs/method.md)"),
    )

    wall_volume: Literal["lattice", "akinci"] = field(
        default="lattice",
        metadata=_doc("the domain walls' particle volumes psi_b: lattice (psi_b = the fluid particle mass: the walls continue the fluid's rest lattice, so a fluid particle in a corner sees the interior's lattice) or akinci (psi_b = scale rho0 / sum_k W_bk over the boundary particles, Akinci et al. 2012: about 13 % off at the tank's corners); obstacles always use akinci"),
    )
    wall_velocity: Literal["extrapolated", "zero"] = field(
        default="extrapolated",
        metadata=_doc("wall particles' velocity in the wall friction: extrapolated (u_b = -(sum_f u_f W_bf) / sum_f W_bf over its fluid neighbours, so the velocity vanishes at the wall face: the no-slip condition of Adami et al. 2012) or zero (u_b = 0 at the wall particles, half a spacing and more behind the face: the fluid slips); acts only with viscosity > 0"),
    )

    def __post_init__(self):
        _check(self.viscosity >= 0, "viscosity", "must be >= 0")

    def wall_pressure(self, solver: "SolverSettings") -> str:
        """The wall-pressure model this solver runs with ("auto" resolved: adami under PCISPH and under WCSPH on the
        continuity density and under DFSPH, akinci under WCSPH on the density summation)."""
        if self.pressure != "auto":
            return self.pressure
        if solver.method in ("pcisph", "dfsph") or (solver.method == "wcsph" and solver.wcsph.density == "continuity"):
            return "adami"
        return "akinci"


@dataclass(frozen=True)
class ScaleSettings:
    """One vorticity scale: its force weight k (Section 4.6) and its vorticity evolution (Eq. 12)."""

    k: float = field(default=0.0, metadata=_doc("turbulence-scaling weight k_L / k_N / k_S in f_ext = k_L f_L + k_N f_N + k_S f_S; 0 = off (no kernel, no memory); 0..10"))
    source_rate: float = field(
        default=50.0, metadata=_doc("Eq. 12 source T(u) = source_rate (omega_computed - omega_carried) [1/s]; large = carried equals computed")
    )
    attenuation: float = field(default=2.0, metadata=_doc("Eq. 12 attenuation: carried vorticity decays as exp(-attenuation t) [1/s], >= 0"))

    def __post_init__(self):
        _check(0.0 <= self.k <= 10.0, "k", f"must be in [0, 10], got {self.k}")
        _check(self.source_rate > 0.0, "source_rate", f"must be positive, got {self.source_rate}")
        _check(self.attenuation >= 0.0, "attenuation", f"must be >= 0, got {self.attenuation}")


@dataclass(frozen=True)
class LargeScaleSettings(ScaleSettings):
    """Large scale: instant kernels (Sections 4.2-4.3)."""

    kernel_radius_factor: float = field(default=3.0, metadata=_doc("instant-kernel radius h_L = factor * H (H: SPH support); 1.5..8"))
    kernel_spacing_factor: float = field(default=0.6, metadata=_doc("Poisson-disk minimum distance between kernels = factor * h_L; 0.3..1"))
    regenerate_every: int = field(default=1, metadata=_doc("regenerate the instant kernels every this many frames (the paper: 1)"))
    curl_form: Literal["symmetric", "difference"] = field(
        default="difference",
        metadata=_doc("'difference': the curl of the corrected velocity gradient over the kernels, zero for a uniform flow and exact "
                      "for a rigid rotation on Poisson-disk kernels; 'symmetric': Eq. 5 as the paper writes it (Price 2009), which "
                      "pushes uniformly moving water (not zero on irregular kernels)"),
    )

    def __post_init__(self):
        super().__post_init__()
        _check(1.5 <= self.kernel_radius_factor <= 8.0, "kernel_radius_factor", f"must be in [1.5, 8], got {self.kernel_radius_factor}")
        _check(0.3 <= self.kernel_spacing_factor <= 1.0, "kernel_spacing_factor", f"must be in [0.3, 1], got {self.kernel_spacing_factor}")
        _check(self.regenerate_every >= 1, "regenerate_every", "must be >= 1")


@dataclass(frozen=True)
class SmallScaleSettings(ScaleSettings):
    """Small scale: the SSV model (Section 4.5, Algorithm 1)."""

    alpha: float = field(default=0.4, metadata=_doc("low-pass filter weight alpha of Eq. 10; the paper: 0.3..0.5"))
    filter_radius_factor: float = field(default=2.0, metadata=_doc("effective filter radius h_e = factor * H (the paper: 2)"))
    filter: Literal["three_pass", "direct"] = field(
        default="three_pass",
        metadata=_doc("how Eq. 10's filter over h_e is computed: three_pass, three Shepard passes over the H neighbour lists with the weight (1 - (r/R)^2)^(3/2), R = h_e/2, which leave a sine wave's u' within 4 % of the direct filter's (docs/method.md; needs filter_radius_factor <= 2); direct, one walk over h_e as Algorithm 1 writes it"),
    )

    def __post_init__(self):
        super().__post_init__()
        _check(0.3 <= self.alpha <= 0.5, "alpha", f"must be in [0.3, 0.5] (Algorithm 1), got {self.alpha}")
        _check(1.0 <= self.filter_radius_factor <= 3.0, "filter_radius_factor", f"must be in [1, 3], got {self.filter_radius_factor}")
        _check(self.filter == "direct" or self.filter_radius_factor <= 2.0, "filter",
               f"three_pass walks the H neighbour lists, so it needs filter_radius_factor <= 2 (got {self.filter_radius_factor}); use filter = \"direct\"")


CONVENTIONAL_OVERRIDES = ("turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0")
"""``--set`` overrides that turn the paper's method off: a scene's conventional twin (plain leap-frog, no vorticity)."""


@dataclass(frozen=True)
class TurbulenceSettings:
    """The paper's method: Hermite advection (Section 3.2) and multi-scale vorticity confinement (Section 4)."""

    hermite: bool = field(default=False, metadata=_doc("Hermite-interpolated u_t (Eq. 2, Appendix B) instead of the linear mean"))
    hermite_threshold: float = field(default=0.05, metadata=_doc("k_u: correct only where |u_t| > k_u [m/s], >= 0"))
    epsilon: float = field(default=0.1, metadata=_doc("epsilon of Eq. 6, f = epsilon (N x omega); [m/s] for the large and normal scales (omega in 1/s), see docs/method.md; 0..5"))
    large: LargeScaleSettings = field(default_factory=LargeScaleSettings, metadata=_doc("large-scale vorticity (instant kernels)"))
    normal: ScaleSettings = field(default_factory=ScaleSettings, metadata=_doc("normal-scale vorticity (SPH curl, Eq. 3)"))
    small: SmallScaleSettings = field(default_factory=SmallScaleSettings, metadata=_doc("small-scale vorticity (SSV model)"))
    kernel_output: bool = field(default=False, metadata=_doc("write the instant-kernel positions of every frame as their own series (Figure 4)"))
    confine: Literal["vortex_cores", "everywhere"] = field(
        default="vortex_cores",
        metadata=_doc("where Eq. 6 acts: vortex_cores weighs each scale's force by chi = chi_Q chi_nu of that scale's velocity gradient: its rotation dominance max(0, (|Omega|^2 - |S|^2) / (|Omega|^2 + |S|^2)) (1 in a rigid rotation, 0 in a plane shear) times the numerical share nu_num / (nu_num + nu) of its dissipation (docs/method.md); everywhere is Eq. 6 as the paper writes it"),
    )
    numerical_viscosity: float = field(
        default=0.018,
        metadata=_doc("c of the particle scale's numerical viscosity nu_num = c |omega| H^2 in chi_nu (confine = vortex_cores); measured on the 2D vortex, Wendland C2, H = 2d: 0.018 (lab/numerical_viscosity.py); 1e-4..1"),
    )
    rotation_speed_bound: bool = field(
        default=True,
        metadata=_doc("confine = vortex_cores: also weigh each scale's force by chi_U = min(1, |omega| l / epsilon), l = H (the normal and small scales) or h_L (the large): Eq. 6's speed epsilon is bounded by the vortex's own rotation speed across the scale, so SPH noise (about 1 mm/s in still water) is not confined at full strength (docs/method.md)"),
    )
    external_force: Literal["after_solve", "before_solve"] = field(
        default="after_solve",
        metadata=_doc("where f_ext (confinement, and the viscosity on the Hermite u_t) enters: after_solve adds this step's f_ext to u_{t+1/2} and a_t after the pressure solve; before_solve adds it to the next step's non-pressure forces, so the pressure solve and the Hermite tangents see it (one step late)"),
    )

    def __post_init__(self):
        _check(self.hermite_threshold >= 0.0, "hermite_threshold", "must be >= 0")
        _check(0.0 <= self.epsilon <= 5.0, "epsilon", f"must be in [0, 5], got {self.epsilon}")
        _check(1e-4 <= self.numerical_viscosity <= 1.0, "numerical_viscosity", f"must be in [1e-4, 1], got {self.numerical_viscosity}")

    def active_scales(self) -> tuple[str, ...]:
        """The vorticity scales this scene computes, in the order large, normal, small: epsilon > 0 and k > 0
        (the one place this rule is written)."""
        if self.epsilon <= 0:
            return ()
        return tuple(name for name in ("large", "normal", "small") if getattr(self, name).k > 0)

    @property
    def any_vorticity(self) -> bool:
        return bool(self.active_scales())


ShapeName = Literal["box", "sphere", "cylinder", "mesh"]
_SHAPE_KEYS = {
    "box": {"lo", "hi"},
    "sphere": {"center", "radius"},
    "cylinder": {"base", "axis", "radius", "height"},
    "mesh": {"file"},
}
_SHAPE_OPTIONAL = {"box": set(), "sphere": set(), "cylinder": set(), "mesh": {"scale", "translate"}}


@dataclass(frozen=True)
class Obstacle:
    """A static solid sampled with boundary particles; written once as a surface beside the series."""

    shape: ShapeName = field(metadata=_doc("'box' (lo, hi) | 'sphere' (center, radius) | 'cylinder' (base, axis, radius, height) | 'mesh' (file[, scale, translate])"))
    name: str = field(default="", metadata=_doc("label for output files; default shape + index"))
    lo: Optional[Vec3] = field(default=None, metadata=_doc("box lower corner [m]"))
    hi: Optional[Vec3] = field(default=None, metadata=_doc("box upper corner [m]"))
    center: Optional[Vec3] = field(default=None, metadata=_doc("sphere centre [m]"))
    radius: Optional[float] = field(default=None, metadata=_doc("sphere or cylinder radius [m]"))
    base: Optional[Vec3] = field(default=None, metadata=_doc("cylinder base centre [m]"))
    axis: Optional[Axis] = field(default=None, metadata=_doc("cylinder axis 'x'|'y'|'z'"))
    height: Optional[float] = field(default=None, metadata=_doc("cylinder length along its axis [m]"))
    file: Optional[str] = field(default=None, metadata=_doc("closed OBJ/STL mesh, relative to the scene file"))
    scale: float = field(default=1.0, metadata=_doc("mesh scale factor"))
    translate: Vec3 = field(default=(0.0, 0.0, 0.0), metadata=_doc("mesh translation [m]"))

    def __post_init__(self):
        given = {f.name for f in dataclasses.fields(self) if f.name in _ALL_SHAPE_KEYS and getattr(self, f.name) is not None}
        need = _SHAPE_KEYS[self.shape]
        missing = sorted(need - given)
        _check(not missing, missing[0] if missing else "", f"a {self.shape} obstacle needs '{missing[0] if missing else ''}'")
        extra = sorted(given - need)
        _check(not extra, extra[0] if extra else "", f"does not apply to a {self.shape} obstacle (it takes {', '.join(sorted(need))})")
        if self.radius is not None:
            _check(self.radius > 0, "radius", f"must be positive, got {self.radius}")
        if self.height is not None:
            _check(self.height > 0, "height", f"must be positive, got {self.height}")
        if self.shape == "box":
            for a in range(3):
                _check(self.hi[a] > self.lo[a], "hi", f"must exceed lo on axis {AXES[a]}")
        _check(self.scale > 0, "scale", "must be positive")


_ALL_SHAPE_KEYS = {"lo", "hi", "center", "radius", "base", "axis", "height", "file"}

VORTICITY_FIELDS = tuple(
    f"vorticity_{scale}{suffix}" for scale in ("large", "normal", "small") for suffix in ("", "_magnitude")
)
OUTPUT_FIELDS = ("velocity", "speed", "density", "pressure", "id") + VORTICITY_FIELDS


@dataclass(frozen=True)
class OutputSettings:
    """What is written and how often."""

    frames: int = field(default=100, metadata=_doc("number of output frames after the initial one, >= 0"))
    frame_rate: float = field(default=50.0, metadata=_doc("output frames per simulated second [1/s]"))
    directory: str = field(default="", metadata=_doc("run folder; default runs/<scene name>; --out overrides"))
    compressor: Literal["lz4", "zlib", "none"] = field(default="lz4", metadata=_doc("VTK XML compressor"))
    fields: tuple[str, ...] = field(default=(), metadata=_doc("point fields to write; empty: every field the scene computes"))

    def __post_init__(self):
        _check(self.frames >= 0, "frames", f"must be >= 0, got {self.frames}")
        _check(self.frame_rate > 0 and _finite(self.frame_rate), "frame_rate", f"must be positive, got {self.frame_rate}")

    @property
    def frame_dt(self) -> float:
        return 1.0 / self.frame_rate


@dataclass(frozen=True)
class Scene:
    """A whole simulation setup. See ``docs/scene_format.md``."""

    name: str = field(metadata=_doc("scene name, used for the run folder and series name"))
    domain: Domain = field(metadata=_doc("simulation box"))
    particles: Particles = field(metadata=_doc("resolution"))
    description: str = field(default="", metadata=_doc("free text"))
    fluid: Fluid = field(default_factory=Fluid, metadata=_doc("fluid material"))
    fluid_blocks: tuple[FluidBlock, ...] = field(default=(), metadata=_doc("boxes of fluid ([[fluid_blocks]])"))
    emitters: tuple[Emitter, ...] = field(default=(), metadata=_doc("particle sources ([[emitters]])"))
    initial_flow: Optional[InitialFlow] = field(default=None, metadata=_doc("analytic initial velocity"))
    gravity: Vec3 = field(default=(0.0, -9.81, 0.0), metadata=_doc("gravitational acceleration [m/s^2] (y is up)"))
    solver: SolverSettings = field(default_factory=SolverSettings, metadata=_doc("pressure solver and time step"))
    boundary: BoundarySettings = field(default_factory=BoundarySettings, metadata=_doc("wall treatment"))
    turbulence: TurbulenceSettings = field(default_factory=TurbulenceSettings, metadata=_doc("the paper's turbulence method (all off by default)"))
    obstacles: tuple[Obstacle, ...] = field(default=(), metadata=_doc("static solids ([[obstacles]])"))
    output: OutputSettings = field(default_factory=OutputSettings, metadata=_doc("output"))
    source_dir: str = field(default=".", metadata={"doc": "folder of the scene file (set by the loader)", "internal": True})

    def __post_init__(self):
        _check(bool(self.name.strip()), "name", "must not be empty")
        _check(all(c.isalnum() or c in "-_." for c in self.name), "name", f"may hold letters, digits, '-', '_', '.' only, got {self.name!r}")
        _check(any(c.isalnum() for c in self.name), "name", f"must contain a letter or digit, got {self.name!r}")
        _check(len(self.fluid_blocks) + len(self.emitters) > 0, "fluid_blocks", "the scene has no fluid: add a [[fluid_blocks]] or an [[emitters]] table")
        for i, em in enumerate(self.emitters):
            for a in range(3):
                _check(self.domain.lo[a] <= em.center[a] <= self.domain.hi[a], f"emitters.{i}.center", f"lies outside the domain on axis {AXES[a]}")
            _check(em.radius >= self.particles.spacing, f"emitters.{i}.radius", f"must be at least one spacing ({self.particles.spacing} m)")
        lo, hi = self.domain.lo, self.domain.hi
        d = self.particles.spacing
        for i, blk in enumerate(self.fluid_blocks):
            for a in range(3):
                _check(
                    blk.lo[a] >= lo[a] - 1e-9 and blk.hi[a] <= hi[a] + 1e-9,
                    f"fluid_blocks.{i}",
                    f"fluid block [{_fmt(blk.lo)}, {_fmt(blk.hi)}] lies outside the domain [{_fmt(lo)}, {_fmt(hi)}] on axis {AXES[a]}",
                )
                _check(blk.hi[a] - blk.lo[a] >= d * 0.999, f"fluid_blocks.{i}.hi", f"block is thinner than one particle spacing on axis {AXES[a]}")
        H = self.particles.support_radius
        for ax in self.domain.periodic:
            a = AXES.index(ax)
            L = hi[a] - lo[a]
            _check(L > 2.0 * H, "domain.periodic", f"periodic axis {ax} is {L} m long; it must exceed twice the kernel support ({2 * H} m)")
            n = L / d
            _check(abs(n - round(n)) < 1e-6 * max(1.0, n), "domain.periodic", f"periodic axis {ax} length {L} m must be a whole number of spacings ({d} m)")
        if self.solver.particle_shifting > 0.0:
            filled = _union_volume([(b.lo, b.hi) for b in self.fluid_blocks]) / float(np.prod(np.subtract(hi, lo)))
            _check(not self.emitters and filled > 1.0 - 1e-6, "solver.particle_shifting",
                   "applies only to flows without a free surface (fluid blocks that fill the domain, no emitters); this scene's "
                   f"fluid fills {100 * filled:.1f} % of the domain{' and has emitters' if self.emitters else ''}: "
                   "at a free surface the shifting pushes particles out of the water (set it to 0)")
        method = self.solver.method
        if method in ("pcisph", "dfsph") and getattr(self.solver, method).density == "surface_carried":
            _check(not self.emitters, f"solver.{method}.density",
                   "surface_carried does not apply with emitters: an emitted jet's support fills as it is emitted and the carried "
                   "density takes that for compression, which pushes the jet apart; use \"summation\"")
            _check(not self.obstacles, f"solver.{method}.density",
                   "surface_carried does not apply with obstacles: beside an obstacle's boundary particles the support's first "
                   "moment does not vanish, so the fluid along it is taken for a free surface and pushed as its sum changes; "
                   "use \"summation\"")
        for i, f in enumerate(self.output.fields):
            _check(f in OUTPUT_FIELDS, f"output.fields.{i}", f"unknown field {f!r}; known: {', '.join(OUTPUT_FIELDS)}")
        for i, ob in enumerate(self.obstacles):
            if ob.shape == "mesh":
                path = Path(self.source_dir) / ob.file
                try:
                    found = path.is_file()
                except (OSError, ValueError) as err:
                    raise SceneError(f"obstacles.{i}.file", f"cannot use mesh file name {str(path)[:80]!r}...: {err}") from None
                _check(found, f"obstacles.{i}.file", f"mesh file not found: {path}")

    @property
    def surface_carried_density(self) -> bool:
        """Whether PCISPH's or DFSPH's density is the surface-carried one (solver/density.py): the scene's
        ``solver.<method>.density``, where "auto" means surface_carried unless the scene has emitters or obstacles."""
        method = self.solver.method
        if method not in ("pcisph", "dfsph"):
            return False
        choice = getattr(self.solver, method).density
        return choice == "surface_carried" or (choice == "auto" and not self.emitters and not self.obstacles)

    @property
    def run_directory(self) -> str:
        return self.output.directory or f"runs/{self.name}"

    def obstacle_path(self, ob: Obstacle) -> Path:
        return Path(self.source_dir) / (ob.file or "")


def _union_volume(boxes) -> float:
    """Volume of a union of axis-aligned boxes (lo, hi), exact: the boxes' faces cut space into cells, each in or out."""
    if not boxes:
        return 0.0
    cuts = [np.unique([c for lo, hi in boxes for c in (lo[a], hi[a])]) for a in range(3)]
    inside = np.zeros([len(c) - 1 for c in cuts], dtype=bool)
    for lo, hi in boxes:
        idx = [slice(np.searchsorted(cuts[a], lo[a]), np.searchsorted(cuts[a], hi[a])) for a in range(3)]
        inside[tuple(idx)] = True
    widths = np.einsum("i,j,k->ijk", *[np.diff(c) for c in cuts])
    return float(widths[inside].sum())


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


# ----------------------------------------------------------------------------------------
# Generic typed parsing
# ----------------------------------------------------------------------------------------


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of ({_type_name(args[0])})"
        return f"a list of {len(args)} numbers"
    if origin is Union:
        return " or ".join(_type_name(a) for a in typing.get_args(tp) if a is not type(None))
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def _describe(value) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return f"{type(value).__name__} {value!r}"


def _convert(tp, value, path: str):
    origin = typing.get_origin(tp)
    if origin is Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(args[0], value, path)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(path, f"expected a number, got {_describe(value)}")
        try:
            number = float(value)
        except OverflowError:
            raise SceneError(path, "expected a finite number, got an integer too large for a float") from None
        if not math.isfinite(number):
            raise SceneError(path, f"expected a finite number, got {value}")
        return number
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise SceneError(path, f"expected an integer, got {_describe(value)}")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(path, f"expected true or false, got {_describe(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(path, f"expected a string, got {_describe(value)}")
        return value
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise SceneError(path, f"expected {_type_name(tp)}, got {_describe(value)}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list):
            raise SceneError(path, f"expected {_type_name(tp)}, got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{path}.{i}") for i, v in enumerate(value))
        if len(value) != len(args):
            raise SceneError(path, f"expected {_type_name(tp)}, got {_describe(value)}")
        return tuple(_convert(a, v, f"{path}.{i}") for i, (a, v) in enumerate(zip(args, value)))
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, path)
    raise TypeError(f"unsupported scene type {tp}")


def _build(cls, data, path: str, extra: Optional[dict] = None):
    if not isinstance(data, dict):
        raise SceneError(path, f"expected a table, got {_describe(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    unknown = [k for k in data if k not in fields]
    if unknown:
        key = f"{path}.{unknown[0]}" if path else unknown[0]
        raise SceneError(key, f"unknown key; {('the table ' + repr(path)) if path else 'a scene'} takes: {', '.join(fields)}")
    kwargs = dict(extra or {})
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise SceneError(sub, f"missing; expected {_type_name(hints[name])} ({f.metadata.get('doc', '')})")
    try:
        return cls(**kwargs)
    except SceneError as err:
        key = f"{path}.{err.path}" if path and err.path else (path or err.path)
        raise SceneError(key, err.detail) from None


def parse_override(text: str) -> tuple[list[str], object]:
    """Parse ``key.path=value`` (value in TOML syntax; bare words become strings)."""
    if "=" not in text:
        raise SceneError("", f"--set expects key.path=value, got {text!r}")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise SceneError("", f"--set expects key.path=value, got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def apply_override(data: dict, keys: list[str], value) -> None:
    """Set ``data[k0][k1]... = value`` creating tables as needed; integer parts index lists."""
    node = data
    for i, k in enumerate(keys[:-1]):
        if isinstance(node, list):
            idx = _index(node, k, keys[: i + 1])
            node = node[idx]
            continue
        if k not in node:
            node[k] = {}
        node = node[k]
        if not isinstance(node, (dict, list)):
            raise SceneError(".".join(keys[: i + 1]), "is a value, not a table")
    last = keys[-1]
    if isinstance(node, list):
        node[_index(node, last, keys)] = value
    else:
        node[last] = value


def _index(node: list, k: str, keys: list[str]) -> int:
    try:
        idx = int(k)
    except ValueError:
        raise SceneError(".".join(keys), "indexes a list: use a number") from None
    if not 0 <= idx < len(node):
        raise SceneError(".".join(keys), f"index out of range (the list has {len(node)} entries)")
    return idx


def scene_from_dict(data: dict, *, source_dir: str = ".") -> Scene:
    """Build and validate a :class:`Scene` from a plain dict (parsed TOML)."""
    return _build(Scene, data, "", extra={"source_dir": source_dir})


def load_scene(path: Union[str, Path], overrides: typing.Sequence[str] = ()) -> Scene:
    """Read a scene file, apply ``key.path=value`` overrides, and validate it.

    Raises
    ------
    SceneError
        For a missing or malformed file, an unknown key, a wrong type or an
        impossible value; the message is one line naming the key.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError("", f"scene file not found: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise SceneError("", f"{path} is not valid TOML: {err}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError("", f"cannot read scene file {path}: {err}") from None
    for text in overrides:
        keys, value = parse_override(text)
        apply_override(data, keys, value)
    return scene_from_dict(data, source_dir=str(path.parent.resolve()))


def scene_to_dict(obj) -> dict:
    """A scene back as plain data (for field data, checkpoints and docs)."""
    out = {}
    for f in dataclasses.fields(obj):
        if f.metadata.get("internal"):
            continue
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            value = scene_to_dict(value)
        elif isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
            value = [scene_to_dict(v) for v in value]
        elif isinstance(value, tuple):
            value = list(value)
        if value is not None:
            out[f.name] = value
    return out


def document_dataclass(cls, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """(key path, type, default, doc) rows for every field, for docs generation."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        tp = hints[f.name]
        key = f"{prefix}{f.name}"
        inner = tp
        if typing.get_origin(tp) is tuple and typing.get_args(tp)[-1] is Ellipsis:
            inner = typing.get_args(tp)[0]
            key_sub = f"{key}[]."
        else:
            key_sub = f"{key}."
        if typing.get_origin(inner) is Union:
            inner = [a for a in typing.get_args(inner) if a is not type(None)][0]
        if f.default is not dataclasses.MISSING:
            default = repr(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            default = "(table)" if dataclasses.is_dataclass(inner) else repr(f.default_factory())
        else:
            default = "required"
        rows.append((key, _type_name(tp), default, f.metadata.get("doc", "")))
        if dataclasses.is_dataclass(inner):
            rows.extend(document_dataclass(inner, key_sub))
    return rows
