"""The paper's method as a list of passes inserted after the kick (Figure 1 of the paper).

Order inside one step (after u_{t+1/2} = u_{t-1/2} + dt a_t):

1. u_t: linear mean, or Hermite-corrected (Section 3.2, Eq. 2) where |u_t| > k_u.
2. With Hermite on, viscosity is evaluated on that u_t here (instead of on the
   extrapolated u_t inside a_t) -- the paper's point that u_t feeds viscosity.
3. Each enabled scale: computed vorticity -> carried vorticity (Eq. 12) -> confinement (Eq. 6).
   The scales share their neighbour walks: one for viscosity at t, the SPH curl and div tau, one for
   Eq. 12 of every scale, one for Eq. 6 of every scale (solver/turbulence/vorticity.py, fused kernels).
4. f_ext = k_L f_L + k_N f_N + k_S f_S (+ viscosity) is added: u_{t+1/2} += dt f_ext, a_t += f_ext.

A scale whose k is 0 contributes no pass and allocates nothing.
"""

from __future__ import annotations

from typing import Callable

import warp as wp

from .hermite import velocity_at_t
from .vorticity import ScaleState, apply_external_force, confine_all, evolve_all, ssv_filter_velocity, vorticity_walk

SCALES = ("large", "normal", "small")


class _Scale:
    """Arrays of one vorticity scale: computed omega, the carried omega and Eq. 12's output buffer."""

    def __init__(self, settings, capacity: int, device):
        self.settings = settings
        z = lambda: wp.zeros(capacity, dtype=wp.vec3, device=device)  # noqa: E731
        self.computed = z()
        self.carried = z()
        self.carried_next = z()  # committed into carried by confine_all, per particle (no host-side swap:
        # a captured graph replays fixed array addresses, so a swap made while capturing would never happen again)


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
                params=sim.params, model=sim.model, settings=cfg.large, capacity=cap, periodic=any(sim.model.periodic), device=dev,
                block_dim=sim.block_dim,
            )
            self.direction_large = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self._dummy_vec = wp.zeros(1, dtype=wp.vec3, device=dev)  # stands in for a disabled scale's arrays
        self._dummy_mat = wp.zeros(1, dtype=wp.mat33, device=dev)
        self._scale_states = [self._scale_state(name) for name in SCALES]

    def _scale_state(self, name: str) -> ScaleState:
        st = ScaleState()
        sc = self.scales.get(name)
        st.enabled = 1 if sc is not None else 0
        st.computed = sc.computed if sc else self._dummy_vec
        st.carried = sc.carried if sc else self._dummy_vec
        st.carried_next = sc.carried_next if sc else self._dummy_vec
        settings = sc.settings if sc else None
        st.source_rate = float(settings.source_rate) if sc else 0.0
        st.attenuation = float(settings.attenuation) if sc else 0.0
        st.strength = float(settings.k * self.cfg.epsilon) if sc else 0.0
        return st

    # ------------------------------------------------------------------ passes

    def passes(self) -> list[tuple[str, Callable[[], None]]]:
        """The method's passes in step order; names are the per-pass profile's rows.

        Fused (docs/performance.md, Finding 9): viscosity at t, the normal scale's curl and the SSV
        div tau share one neighbour walk; Eq. 12 for all scales is one walk, Eq. 6 for all scales
        another (which also commits the carried vorticity).
        """
        if not self.active:
            return []
        out = [("velocity at t (Hermite)" if self.cfg.hermite else "velocity at t (linear)", self._velocity_at_t)]
        if "large" in self.scales:
            out.append(("vorticity large (instant kernels)", self._large))
        if "small" in self.scales:
            out.append(("vorticity small: 2H filter (SSV)", self._small_filter))
        if self.hermite_viscosity or "normal" in self.scales or "small" in self.scales:
            out.append(("neighbour walk: viscosity at t, SPH curl, div tau", self._walk))
        if self.scales:
            out.append(("vorticity evolution (Eq. 12)", self._evolve))
            out.append(("vorticity confinement (Eq. 6)", self._confine))
        out.append(("external force", self._apply))
        return out

    @property
    def replaces_viscosity(self) -> bool:
        """True when viscosity is applied here on the Hermite u_t instead of inside a_t."""
        return self.active and self.hermite_viscosity

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.sim.device, block_dim=self.sim.block_dim)

    def _velocity_at_t(self):
        s = self.sim.state
        self._launch(velocity_at_t, s.count, [s.v_half_prev, s.v_half, s.accel_prev, s.accel, s.dt, 1 if self.cfg.hermite else 0, self.cfg.hermite_threshold, s.u])

    def _large(self):
        s = self.sim.state
        self.kernels.compute(s.x, s.u, s.rho, s.count, self.scales["large"].computed, self.direction_large)

    def _small_filter(self):
        sim, s = self.sim, self.sim.state
        grid, im = sim.fluid_nb.grid.view, sim.fluid_nb.use_images
        self._launch(ssv_filter_velocity, s.count, [grid, s.x, s.u, sim.params, im, self.filter_radius, self.cfg.small.alpha, self.u_bar, self.u_prime, self.tau])

    def _walk(self):
        sim, s = self.sim, self.sim.state
        ssv = "small" in self.scales
        self._launch(
            vorticity_walk,
            s.count,
            [s.x, s.u, s.rho, sim.fluid_nb.lists, sim.bx, sim.bpsi, sim.bnd_nb.lists, sim.params,
             1 if self.hermite_viscosity else 0, 1 if "normal" in self.scales else 0, 1 if ssv else 0,
             self.tau if ssv else self._dummy_mat, self.u_prime if ssv else self._dummy_vec, self.accel_ext,
             self.scales["normal"].computed if "normal" in self.scales else self._dummy_vec,
             self.force_sgs if ssv else self._dummy_vec, self.scales["small"].computed if ssv else self._dummy_vec],
        )

    def _evolve(self):
        sim, s = self.sim, self.sim.state
        self._launch(evolve_all, s.count, [s.x, s.rho, sim.fluid_nb.lists, sim.params, sim.model.viscosity, s.dt, *self._scale_states])

    def _confine(self):
        sim, s = self.sim, self.sim.state
        direction = self.direction_large if "large" in self.scales else self._dummy_vec
        self._launch(confine_all, s.count, [s.x, s.rho, sim.fluid_nb.lists, sim.params, direction, *self._scale_states, self.accel_ext])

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
