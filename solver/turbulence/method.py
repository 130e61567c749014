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

from ..neighbors import slot_gradients
from .hermite import velocity_at_t
from .evolution import ScaleState
from .ssv import ssv_filter_velocity, three_pass_filter
from .vorticity import SCALES, apply_external_force, confine_walk, evolve_walk, vorticity_walk


class _Scale:
    """Arrays of one vorticity scale: computed omega, the carried omega and Eq. 12's output buffer."""

    def __init__(self, settings, capacity: int, device, weighted: bool):
        self.settings = settings
        z = lambda: wp.zeros(capacity, dtype=wp.vec3, device=device)  # noqa: E731
        self.weight = wp.zeros(capacity, dtype=float, device=device) if weighted else None  # chi of Eq. 6's force (confine = "vortex_cores")
        self.computed = z()
        self.carried = z()
        self.carried_next = z()  # committed into carried by the confinement walk, per particle (no host-side swap:
        # a captured graph replays fixed array addresses, so a swap made while capturing would never happen again)


class TurbulenceMethod:
    """The paper's method for one run: its arrays and its passes (inserted after the kick).

    Parameters (named inputs, no simulation): ``cfg`` the scene's ``turbulence`` table, ``model`` and
    ``params`` the run's constants, ``state`` the particle state, ``fluid`` the fluid neighbour search
    (lists, cell grid), ``boundary`` the :class:`~solver.boundary.Boundary` (x, psi, lists), ``launch``
    the :class:`~solver.passes.Launcher`, ``periodic`` whether any axis wraps.
    """

    def __init__(self, cfg, *, model, params, state, fluid, boundary, launch, periodic: bool):
        self.cfg = cfg
        self.model, self.params, self.state = model, params, state
        self.fluid, self.boundary, self.launch = fluid, boundary, launch
        dev, cap = state.device, state.capacity
        self.cores = cfg.confine == "vortex_cores"
        self.speed_bound = cfg.epsilon if self.cores and cfg.rotation_speed_bound else 0.0  # chi_U's epsilon (0: no bound)
        self.scales: dict[str, _Scale] = {name: _Scale(getattr(cfg, name), cap, dev, self.cores) for name in cfg.active_scales()}
        self.hermite_viscosity = cfg.hermite and model.viscosity > 0
        self.active = cfg.hermite or bool(self.scales)
        self.kernels = None
        self.gradient_source = None  # () -> the step's per-slot gradients where the solver keeps them (read_slot_gradients)
        self.external_before_solve = self.active and cfg.external_force == "before_solve"
        if not self.active:
            return
        self.accel_ext = wp.zeros(cap, dtype=wp.vec3, device=dev)
        if "small" in self.scales:
            self.u_prime = wp.zeros(cap, dtype=wp.vec3, device=dev)
            self.tau = wp.zeros(cap, dtype=wp.mat33, device=dev)
            self.filter_radius = cfg.small.filter_radius_factor * model.support
            self.pass_filter = cfg.small.filter == "three_pass"
            if self.pass_filter:  # two passes' means of u and u u^T (its diagonal and upper triangle)
                self.filter_means = [[wp.zeros(cap, dtype=wp.vec3, device=dev) for _ in range(3)] for _ in range(2)]
        if "large" in self.scales:
            from .instant_kernels import InstantKernels

            self.kernels = InstantKernels(params=params, model=model, settings=cfg.large, capacity=cap, periodic=periodic, device=dev,
                                          block_dim=launch.block_dim, launch=launch, numerical_viscosity=cfg.numerical_viscosity,
                                          speed_bound=self.speed_bound, fluid_grid=fluid.grid)
            self.direction_large = wp.zeros(cap, dtype=wp.vec3, device=dev)
        self._scale_states = [self._scale_state(name) for name in SCALES]  # a scale that is off: an empty struct
        self._make_walks(cached=False)

    def _make_walks(self, cached: bool) -> None:
        on = tuple(name in self.scales for name in SCALES)
        self._walk_kernel = vorticity_walk(self.hermite_viscosity, "normal" in self.scales, "small" in self.scales, self.cores, cached)
        self._evolve_kernel = evolve_walk(*on, self.model.viscosity > 0.0, cached)
        self._confine_kernel = confine_walk(*on, self.cores, cached)

    def read_slot_gradients(self, source: Callable[[], tuple]) -> None:
        """Walk on the pair gradients ``source()`` returns (a solver's ``gradient_cache``: DFSPH's density pass fills it each
        step, and the positions hold still until the drift) instead of evaluating them: the same bits, fewer operations."""
        if self.active:
            self.gradient_source = source
            self._make_walks(cached=True)

    def _gradients(self):
        return slot_gradients(self.gradient_source() if self.gradient_source is not None else None)

    @staticmethod
    def bytes_per_particle(cfg) -> int:
        """Device bytes per particle slot the method allocates for ``cfg`` (the memory pre-check)."""
        if not (cfg.hermite or cfg.active_scales()):
            return 0
        per = 12  # f_ext
        for name in cfg.active_scales():
            per += 36 + (4 if cfg.confine == "vortex_cores" else 0)  # computed, carried, Eq. 12's output (and chi)
            per += {"small": 12 + 36 + (72 if cfg.small.filter == "three_pass" else 0), "large": 12}.get(name, 0)  # u', tau (and two filter passes' means); N_L
        return per

    def _scale_state(self, name: str) -> ScaleState:
        """The scale's arrays and Eq. 12 / Eq. 6 constants; empty for a scale that is off (compiled out of the walks)."""
        st = ScaleState()
        sc = self.scales.get(name)
        if sc is None:
            return st
        st.computed, st.carried, st.carried_next = sc.computed, sc.carried, sc.carried_next
        st.source_rate = float(sc.settings.source_rate)
        st.attenuation = float(sc.settings.attenuation)
        st.strength = float(sc.settings.k * self.cfg.epsilon)
        if sc.weight is not None:
            st.weight = sc.weight
        return st

    # ------------------------------------------------------------------ passes

    def passes(self) -> list[tuple[str, Callable[[], None]]]:
        """The method's passes in step order; names are the per-pass profile's rows.

        Fused (docs/performance.md, "Fused method walks"): viscosity at t, the normal scale's curl and the SSV
        div tau share one neighbour walk; Eq. 12 for all scales is one walk, Eq. 6 for all scales
        another (which also commits the carried vorticity).
        """
        if not self.active:
            return []
        out = [("velocity at t (Hermite)" if self.cfg.hermite else "velocity at t (linear)", self._velocity_at_t)]
        if "large" in self.scales:
            out.append(("vorticity large (instant kernels)", self._large))
        if "small" in self.scales:
            out.append(("vorticity small: 2H filter (SSV)", self._small_filter))  # either form (turbulence.small.filter)
        if self.hermite_viscosity or "normal" in self.scales or "small" in self.scales:
            out.append(("neighbour walk: viscosity at t, SPH curl, div tau", self._walk))
        if self.scales:
            out.append(("vorticity evolution (Eq. 12)", self._evolve))
            out.append(("vorticity confinement (Eq. 6)", self._confine))
        if not self.external_before_solve:
            out.append(("external force", self._apply))
        return out

    @property
    def replaces_viscosity(self) -> bool:
        """True when viscosity is applied here on the Hermite u_t instead of inside a_t."""
        return self.active and self.hermite_viscosity

    def _velocity_at_t(self):
        s = self.state
        self.launch(velocity_at_t, s.count, [s.v_half_prev, s.v_half, s.accel_prev, s.accel, s.dt, 1 if self.cfg.hermite else 0, self.cfg.hermite_threshold, s.u])

    def _large(self):
        s = self.state
        large = self.scales["large"]
        self.kernels.compute(s.x, s.u, s.rho, s.count, large.computed, self.direction_large, large.weight)

    def _small_filter(self):
        s = self.state
        alpha = self.cfg.small.alpha
        if self.pass_filter:
            three_pass_filter(self.launch, s.count, s.x, s.u, self.fluid.lists, self.params, 0.5 * self.filter_radius, alpha, self.filter_means,
                              self.u_prime, self.tau)
            return
        grid, im = self.fluid.grid.view, self.fluid.use_images
        self.launch(ssv_filter_velocity, s.count, [grid, s.x, s.u, self.params, im, self.filter_radius, alpha, self.u_prime, self.tau])

    def _walk(self):
        s, b = self.state, self.boundary
        ssv = "small" in self.scales
        normal = self.scales.get("normal")
        if self.hermite_viscosity:
            b.update_velocity(self.launch, s.x, s.u, self.params)
        self.launch(
            self._walk_kernel,
            s.count,
            [s.x, s.u, s.rho, self.fluid.lists, b.x, b.psi, b.velocity, b.lists, self._gradients(), self.params,
             self.tau if ssv else None, self.u_prime if ssv else None, self.accel_ext,
             normal.computed if normal else None, self.scales["small"].computed if ssv else None,
             normal.weight if normal else None, self.scales["small"].weight if ssv else None, float(self.cfg.numerical_viscosity),
             self.speed_bound / self.model.support],
        )

    def _evolve(self):
        s = self.state
        self.launch(self._evolve_kernel, s.count, [s.x, s.rho, self.fluid.lists, self._gradients(), self.params, s.dt, *self._scale_states])

    def _confine(self):
        s = self.state
        direction = self.direction_large if "large" in self.scales else None
        self.launch(self._confine_kernel, s.count, [s.x, s.rho, self.fluid.lists, self._gradients(), self.params, direction, *self._scale_states, self.accel_ext])

    def _apply(self):
        s = self.state
        self.launch(apply_external_force, s.count, [s.v_half, s.accel, self.accel_ext, s.dt])

    @property
    def pending_external_force(self):
        """f_ext held for the next step's non-pressure forces (``external_force = "before_solve"``), else None."""
        return self.accel_ext if self.external_before_solve else None

    def per_particle_arrays(self) -> list:
        """State this method carries between steps (compacted with the particles when some leave)."""
        return [sc.carried for sc in self.scales.values()] + ([self.accel_ext] if self.external_before_solve else [])

    def carried_arrays(self) -> dict:
        """The carried vorticity of each enabled scale by name, and the pending f_ext under "before_solve" (what a checkpoint stores)."""
        out = {name: sc.carried for name, sc in self.scales.items()}
        if self.external_before_solve:
            out["external_force"] = self.accel_ext
        return out

    # ------------------------------------------------------------------ frames

    def start_frame(self, frame_index: int) -> None:
        """Regenerate the instant kernels when this frame is due (the paper: every frame)."""
        if self.kernels is not None and frame_index % self.cfg.large.regenerate_every == 0:
            self.kernels.regenerate(self.state.x, self.state.count, seed=frame_index)

    def output_arrays(self) -> dict:
        """The carried vorticity of each enabled scale by scale name, in the order large, normal, small (device arrays)."""
        return {name: self.scales[name].carried for name in SCALES if name in self.scales}
