"""The paper's method as a list of passes inserted after the kick (Figure 1 of the paper).

Order inside one step (after u_{t+1/2} = u_{t-1/2} + dt a_t):

1. u_t: linear mean, or Hermite-corrected (Section 3.2, Eq. 2) where |u_t| > k_u.
2. With Hermite on, viscosity is evaluated on that u_t here (instead of on the
   extrapolated u_t inside a_t) -- the paper's point that u_t feeds viscosity.
3. Each enabled scale: computed vorticity -> carried vorticity (Eq. 12) -> confinement (Eq. 6).
4. f_ext = k_L f_L + k_N f_N + k_S f_S (+ viscosity) is added: u_{t+1/2} += dt f_ext, a_t += f_ext.

A scale whose k is 0 contributes no pass and allocates nothing.
"""

from __future__ import annotations

from typing import Callable

import warp as wp

from ..forces import compute_accelerations
from .hermite import velocity_at_t
from .vorticity import (
    apply_external_force,
    confinement_force,
    confinement_from_direction,
    evolve_vorticity,
    sph_curl,
    ssv_filter_velocity,
    ssv_vorticity,
)

SCALES = ("large", "normal", "small")


class _Scale:
    """Arrays of one vorticity scale: computed omega, the carried omega and Eq. 12's output buffer."""

    def __init__(self, settings, capacity: int, device):
        self.settings = settings
        z = lambda: wp.zeros(capacity, dtype=wp.vec3, device=device)  # noqa: E731
        self.computed = z()
        self.carried = z()
        self.carried_next = z()

    def commit(self, n: int) -> None:
        """carried <- carried_next on the device (a copy, not a host-side swap of the two arrays: a captured
        graph replays fixed array addresses, so a swap made while capturing would never happen again)."""
        if n:
            wp.copy(self.carried, self.carried_next, count=n)


class TurbulenceMethod:
    """Builds and runs the turbulence passes of one :class:`~solver.simulation.Simulation`."""

    def __init__(self, sim):
        self.sim = sim
        cfg = sim.scene.turbulence
        self.cfg = cfg
        dev, cap = sim.device, sim.state.capacity
        self.scales: dict[str, _Scale] = {}
        if cfg.epsilon > 0:
            for name in SCALES:
                sc = getattr(cfg, name)
                if sc.k > 0:
                    self.scales[name] = _Scale(sc, cap, dev)
        self.hermite_viscosity = cfg.hermite and sim.model.viscosity > 0
        self.active = cfg.hermite or bool(self.scales)
        self.kernels = None
        if not self.active:
            return
        self.accel_ext = wp.zeros(cap, dtype=wp.vec3, device=dev)
        if "small" in self.scales:
            self.u_bar = wp.zeros(cap, dtype=wp.vec3, device=dev)
            self.u_prime = wp.zeros(cap, dtype=wp.vec3, device=dev)
            self.tau = wp.zeros(cap, dtype=wp.mat33, device=dev)
            self.force_sgs = wp.zeros(cap, dtype=wp.vec3, device=dev)
            self.filter_radius = cfg.small.filter_radius_factor * sim.model.support
        if "large" in self.scales:
            from .instant_kernels import InstantKernels

            self.kernels = InstantKernels(
                params=sim.params, model=sim.model, settings=cfg.large, capacity=cap, periodic=any(sim.model.periodic), device=dev
            )
            self.direction_large = wp.zeros(cap, dtype=wp.vec3, device=dev)

    # ------------------------------------------------------------------ passes

    def passes(self) -> list[tuple[str, Callable[[], None]]]:
        if not self.active:
            return []
        out = [("velocity at t (Hermite)" if self.cfg.hermite else "velocity at t (linear)", self._velocity_at_t)]
        if self.hermite_viscosity:
            out.append(("viscosity at t", self._viscosity))
        if "large" in self.scales:
            out.append(("vorticity large (instant kernels)", self._large))
        if "normal" in self.scales:
            out.append(("vorticity normal (SPH curl)", self._normal))
        if "small" in self.scales:
            out.append(("vorticity small (SSV)", self._small))
        out.append(("external force", self._apply))
        return out

    @property
    def replaces_viscosity(self) -> bool:
        """True when viscosity is applied here on the Hermite u_t instead of inside a_t."""
        return self.active and self.hermite_viscosity

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.sim.device)

    def _velocity_at_t(self):
        s = self.sim.state
        self._launch(velocity_at_t, s.count, [s.v_half_prev, s.v_half, s.accel_prev, s.accel, s.dt, 1 if self.cfg.hermite else 0, self.cfg.hermite_threshold, s.u])

    def _viscosity(self):
        sim, s = self.sim, self.sim.state
        self._launch(
            compute_accelerations,
            s.count,
            [s.x, s.u, s.rho, s.pressure, sim.fluid_nb.lists, sim.bx, sim.bpsi, sim.bnd_nb.lists, sim.params, 2, self.accel_ext],
        )

    def _evolve_and_confine(self, scale: _Scale):
        sim, s = self.sim, self.sim.state
        st = scale.settings
        self._launch(
            evolve_vorticity,
            s.count,
            [s.x, scale.computed, scale.carried, s.rho, sim.fluid_nb.lists, sim.params, sim.model.viscosity, s.dt, st.source_rate, st.attenuation, scale.carried_next],
        )
        scale.commit(s.count)
        return st.k * self.cfg.epsilon

    def _normal(self):
        sim, s = self.sim, self.sim.state
        sc = self.scales["normal"]
        self._launch(sph_curl, s.count, [s.x, s.u, s.rho, sim.fluid_nb.lists, sim.params, sc.computed])
        strength = self._evolve_and_confine(sc)
        self._launch(confinement_force, s.count, [s.x, sc.carried, s.rho, sim.fluid_nb.lists, sim.params, strength, self.accel_ext])

    def _small(self):
        sim, s = self.sim, self.sim.state
        sc = self.scales["small"]
        a = self.cfg.small.alpha
        grid = sim.fluid_nb.grid.view
        im = sim.fluid_nb.use_images
        self._launch(ssv_filter_velocity, s.count, [grid, s.x, s.u, sim.params, im, self.filter_radius, a, self.u_bar, self.u_prime, self.tau])
        self._launch(ssv_vorticity, s.count, [s.x, self.tau, self.u_prime, s.rho, sim.fluid_nb.lists, sim.params, self.force_sgs, sc.computed])
        strength = self._evolve_and_confine(sc)
        self._launch(confinement_force, s.count, [s.x, sc.carried, s.rho, sim.fluid_nb.lists, sim.params, strength, self.accel_ext])

    def _large(self):
        s = self.sim.state
        sc = self.scales["large"]
        self.kernels.compute(s.x, s.u, s.rho, s.count, sc.computed, self.direction_large)
        strength = self._evolve_and_confine(sc)
        self._launch(confinement_from_direction, s.count, [self.direction_large, sc.carried, strength, self.accel_ext])

    def _apply(self):
        s = self.sim.state
        self._launch(apply_external_force, s.count, [s.v_half, s.accel, self.accel_ext, s.dt])

    def per_particle_arrays(self) -> list:
        """State this method carries between steps (compacted with the particles when some leave)."""
        return [sc.carried for sc in self.scales.values()]

    # ------------------------------------------------------------------ frames

    def start_frame(self, frame_index: int) -> None:
        """Regenerate the instant kernels when this frame is due (the paper: every frame)."""
        if self.kernels is not None and frame_index % self.cfg.large.regenerate_every == 0:
            s = self.sim.state
            self.kernels.regenerate(s.x, s.count, seed=frame_index)

    def output_arrays(self) -> dict:
        """The carried vorticity of each enabled scale by scale name, in the order large, normal, small (device arrays)."""
        return {name: self.scales[name].carried for name in SCALES if name in self.scales}
