"""Each vorticity scale against known answers: zero for a uniform translation, 2 Omega for a rigid rotation.

The fields are laid on the particles directly (u_t), and the scale's own passes are run by name from
the step's pass list, so what is checked is the computed vorticity of Eq. 3 (normal) and Eq. 5
(large: instant kernels on Poisson-disk samples), and Eq. 11 (small) for the translation. Two
geometries: a fully periodic box (no free surface) and a block of water in an empty box (a free
surface on all six sides, where the plain SPH curl is wrong by up to half).
"""

from __future__ import annotations

import numpy as np
import pytest

from devices import DEVICE
from paths import SCENES
from turbsph.solver.scene import load_scene
from turbsph.solver.simulation import Simulation

METHOD = ["turbulence.hermite=true", "turbulence.epsilon=0.1", "turbulence.large.k=0.5", "turbulence.normal.k=1.0", "turbulence.small.k=0.05"]
GEOMETRIES = {
    # periodic box: every particle has a full neighbourhood
    "periodic": ["domain.periodic=[\"x\",\"y\",\"z\"]", "domain.walls=false", "domain.hi=[0.6,0.6,0.6]", "fluid_blocks.0.lo=[0,0,0]",
                 "fluid_blocks.0.hi=[0.6,0.6,0.6]"],
    # a block with six free surfaces, far from any wall
    "free surface": ["domain.walls=false", "domain.hi=[1.0,1.0,1.0]", "fluid_blocks.0.lo=[0.2,0.2,0.2]", "fluid_blocks.0.hi=[0.7,0.7,0.7]"],
}
UNIFORM = np.array([1.0, 0.5, -0.3])
OMEGA = np.array([0.3, -0.5, 1.0])  # rigid rotation rate [1/s]; the vorticity is 2 Omega


def _sim(geometry: str) -> Simulation:
    overrides = ["gravity=[0,0,0]", "particles.spacing=0.04", *METHOD, *GEOMETRIES[geometry]]
    return Simulation(load_scene(SCENES / "quick.toml", overrides), device=DEVICE)


def _computed(sim: Simulation, velocity) -> dict[str, np.ndarray]:
    """Lay ``velocity(x)`` on the particles as u_t and run each scale's passes; the computed vorticity by scale."""
    s, n = sim.state, sim.particle_count
    x = s.x.numpy()[:n].astype(np.float64)
    u = np.zeros((s.capacity, 3), np.float32)
    u[:n] = velocity(x)
    s.u.assign(u)
    passes = dict(sim.passes)
    sim.regenerate_instant_kernels(seed=7)
    for name in ("vorticity large (instant kernels)", "vorticity small: 2H filter (SSV)", "neighbour walk: viscosity at t, SPH curl, div tau"):
        passes[name]()
    return {name: sc.computed.numpy()[:n] for name, sc in sim.turbulence.scales.items()}, x


@pytest.mark.parametrize("geometry", sorted(GEOMETRIES))
def test_every_scale_is_zero_for_a_uniform_translation(geometry):
    """Broken on purpose: the large scale's paper form (curl_form = "symmetric") gave |omega_L| up to 7 1/s here."""
    sim = _sim(geometry)
    omega, _ = _computed(sim, lambda x: np.tile(UNIFORM, (len(x), 1)))
    assert sorted(omega) == ["large", "normal", "small"]
    scale = np.linalg.norm(UNIFORM) / sim.model.support  # U / H
    for name, w in omega.items():
        assert np.abs(w).max() <= 1e-4 * scale, f"{name}: |omega| up to {np.abs(w).max():.3g} 1/s for a uniform flow"


@pytest.mark.parametrize("scale", ["normal", "large"])
def test_resolved_scales_give_twice_the_rotation_rate_of_a_rigid_rotation(scale):
    """Every particle of a free block, surface and corners included (a rigid rotation is not periodic).

    Broken on purpose: the plain SPH curl (no moment correction) was up to 58 % off at the free surface's corners."""
    sim = _sim("free surface")
    centre = 0.5 * (np.asarray(sim.scene.fluid_blocks[0].lo) + np.asarray(sim.scene.fluid_blocks[0].hi))
    omega, x = _computed(sim, lambda x: np.cross(OMEGA, x - centre))
    error = np.linalg.norm(omega[scale] - 2 * OMEGA, axis=1) / np.linalg.norm(2 * OMEGA)
    print(scale, "largest relative error", error.max(), "mean", error.mean())
    assert error.max() < 2e-3


def test_a_uniformly_moving_block_keeps_its_speed_under_the_full_method():
    """Three frames of a free block moving at U with no gravity: the confinement adds nothing (<= 0.1 % target).

    Broken on purpose: curl_form = "symmetric" (the paper's Eq. 5) changed the mean speed by 0.3 %."""
    overrides = ["gravity=[0,0,0]", "particles.spacing=0.04", *METHOD, *GEOMETRIES["free surface"],
                 "fluid_blocks.0.velocity=[1.0,0.5,-0.3]", "output.frame_rate=50"]
    sim = Simulation(load_scene(SCENES / "quick.toml", overrides), device=DEVICE)
    u0 = np.linalg.norm(sim.frame().point_data["velocity"], axis=1).mean()
    for _ in range(3):
        sim.advance_frame()
    frame = sim.frame()
    u = np.linalg.norm(frame.point_data["velocity"], axis=1).mean()
    assert abs(u / u0 - 1.0) <= 1e-3
    for name in ("large", "normal", "small"):
        assert np.abs(frame.point_data[f"vorticity_{name}"]).max() <= 1e-3 * np.linalg.norm(UNIFORM) / sim.model.support


SHEAR_RATE = 0.8  # [1/s]


@pytest.mark.parametrize("scale", ["normal", "large"])
@pytest.mark.parametrize("rate", [1.0, 0.1])
def test_confinement_weight_is_one_in_a_rigid_rotation_and_zero_in_a_plane_shear(scale, rate):
    """Eq. 6's weight chi = chi_Q chi_nu chi_U (``turbulence.confine = "vortex_cores"``, solver/turbulence/confinement.py)
    from each resolved scale's own velocity gradient, on every particle of a free block: for a rigid rotation (a vortex
    core) chi_Q = 1, chi_nu = nu_num / (nu_num + nu) with nu_num = c |2 Omega| H^2, and chi_U = min(1, |2 Omega| l / epsilon)
    (l = H, or h_L for the large scale): 1 at the full rate (|2 Omega| H = 0.19 m/s > epsilon = 0.1 m/s), 0.19 (normal) and
    0.56 (large) at a tenth of it; 0 for a plane shear u = (gamma y, 0, 0) (|Omega| = |S|: the confinement would push a
    channel's flow along its walls) and for a pure strain (gamma x, -gamma y, 0).

    Broken on purpose: chi = |Omega|^2 / (|Omega|^2 + |S|^2) (no Q-criterion) failed the shear at 0.5 everywhere; the
    large scale's chi taken from the uncorrected G (no L^-1) failed the rotation, chi 0.32-0.95; chi_U with l = H for the
    large scale too failed its slow rotation (chi 0.037 against 0.110)."""
    sim = _sim("free surface")
    centre = 0.5 * (np.asarray(sim.scene.fluid_blocks[0].lo) + np.asarray(sim.scene.fluid_blocks[0].hi))
    nu = sim.model.viscosity / sim.model.viscosity_moment  # the applied viscosity
    omega = rate * OMEGA
    vorticity = np.linalg.norm(2 * omega)
    nu_num = sim.scene.turbulence.numerical_viscosity * vorticity * sim.model.support ** 2
    length = sim.model.support * (sim.scene.turbulence.large.kernel_radius_factor if scale == "large" else 1.0)
    chi_u = min(1.0, vorticity * length / sim.scene.turbulence.epsilon)
    assert (chi_u == 1.0) == (rate == 1.0)  # the bound at work only in the slow rotation
    fields = {
        "rotation": (lambda x: np.cross(omega, x - centre), nu_num / (nu_num + nu) * chi_u),
        "shear": (lambda x: np.stack([SHEAR_RATE * (x[:, 1] - centre[1]), 0 * x[:, 0], 0 * x[:, 0]], axis=1), 0.0),
        "strain": (lambda x: np.stack([SHEAR_RATE * (x[:, 0] - centre[0]), -SHEAR_RATE * (x[:, 1] - centre[1]), 0 * x[:, 0]], axis=1), 0.0),
    }
    n = sim.particle_count
    for name, (velocity, expected) in fields.items():
        _computed(sim, velocity)
        chi = sim.turbulence.scales[scale].weight.numpy()[:n]
        covered = chi > 0 if scale == "large" and expected > 0 else np.ones(n, bool)  # particles with a valid kernel in reach
        assert 0.01 < expected < 0.999 or expected == 0.0  # the factors at work in the rotation
        print(scale, name, "chi in", chi.min(), chi.max(), "covered", covered.mean(), "expected", expected)
        assert covered.mean() > 0.95
        assert np.abs(chi[covered] - expected).max() < 2e-3 * max(expected, 1.0), f"{scale} {name}: chi in [{chi.min():.3g}, {chi.max():.3g}], expected {expected}"
