"""The run's health: the detector's flags read on the host, and the one-line failure messages.

The drift kernel (solver/advection.py) raises device flags for non-finite positions or
velocities, particles escaping through a wall and a collapsing time step, and counts the
particle-steps its wall net stopped at a wall's first layer; the neighbour searches raise an
overflow flag. :class:`HealthCheck` reads them every few steps and at each frame end and turns them
into a :class:`SimulationError` whose message says what, where, when and what to change. A few
netted particle-steps in a frame are a reported event (:meth:`HealthCheck.end_frame`); more than
:data:`WALL_NET_LIMIT` of the fluid's particles a step, averaged over the frame's steps so far
(at each check: every 64 steps on the host loop, at the frame's end on a frame graph), mean the
walls no longer hold the fluid, and the run stops.
"""

from __future__ import annotations

import numpy as np

from .advection import FLAG_BAD_PARTICLE, FLAG_DT_COLLAPSE, FLAG_NETTED, FLAG_NETTED_PARTICLE, FLAG_NONFINITE, FLAG_OUTSIDE

WALL_NET_LIMIT = 1.0e-3  # netted particles per step, as a fraction of the fluid's, averaged over a frame, that stop the run
WALL_NET_MIN = 10  # ... and never fewer than this many particle-steps in the frame (a small scene's cusp event is no failure)


class SimulationError(RuntimeError):
    """A run cannot go on; the message is one line saying what, where, when and what to change."""


def unstable_message(what: str, step: int, t: float, cfl: float) -> str:
    """The one line every instability ends in."""
    return f"simulation unstable: {what} at step {step}, t = {t:.5g} s; try a smaller solver.cfl (now {cfl:g}) or a smaller time step"


def nonfinite_frame_message(x: np.ndarray, u: np.ndarray, ids: np.ndarray, step: int, t: float, cfl: float) -> str:
    """The detector's message for a frame whose own copy is not finite (built from that copy alone: it may
    run on the writer thread while the solver steps on)."""
    bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(u).all(axis=1))
    k = int(np.argmax(bad))
    if np.isfinite(x[k]).all():
        where = f" (particle {int(ids[k])} at ({x[k][0]:.4g}, {x[k][1]:.4g}, {x[k][2]:.4g}) m)"
    else:
        where = f" (particle {int(ids[k])})"
    return unstable_message(f"{int(bad.sum())} particles got non-finite positions or velocities{where}", step, t, cfl)


class HealthCheck:
    """Reads the detector's device flags and raises :class:`SimulationError` with a message built from the state."""

    def __init__(self, state, model, cfl: float, min_dt: float, overflow_flags):
        self.state = state
        self.model = model
        self.cfl = cfl
        self.min_dt = min_dt
        self.overflow_flags = list(overflow_flags)  # one-element int arrays: the neighbour searches' overflow
        self.wall_net_before = 0  # the drift's netted count when the frame began (a running device count)
        self.steps_before = 0  # the step count when the frame began
        self.last_flags = None  # the flags of the last check (host copy)

    @property
    def wall_net_total(self) -> int:
        """Netted particle-steps since the run began, as of the last check (a resumed run counts on from its checkpoint)."""
        return int(self.last_flags[FLAG_NETTED]) if self.last_flags is not None else 0

    def wall_net_limit(self, steps: int) -> int:
        """Netted particle-steps a frame may count in its first ``steps`` steps before the run is unstable."""
        return max(WALL_NET_MIN, int(WALL_NET_LIMIT * self.state.count * max(steps, 1)))

    def steps_in_frame(self) -> int:
        """Steps since the frame began (one host read)."""
        return int(self.state.step_count.numpy()[0]) - self.steps_before

    def end_frame(self):
        """After the frame's last check: the particle-steps the wall net stopped in it and one of the particles it stopped
        (the largest index), with its position now ((count, (id, position)) or (0, None)); the next frame counts from
        here."""
        flags = self.last_flags if self.last_flags is not None else self.state.flags.numpy()
        netted = int(flags[FLAG_NETTED]) - self.wall_net_before
        self.wall_net_before = int(flags[FLAG_NETTED])
        self.steps_before = int(self.state.step_count.numpy()[0])
        if netted <= 0:
            return 0, None
        s = self.state
        k = min(max(int(flags[FLAG_NETTED_PARTICLE]), 0), max(s.count - 1, 0))
        where = (int(s.ids.numpy()[k]), s.x.numpy()[k].copy()) if s.count else None
        s.flags[FLAG_NETTED_PARTICLE : FLAG_NETTED_PARTICLE + 1].zero_()
        return netted, where

    def reset_wall_net(self) -> None:
        """Count from the device's value now (after a checkpoint is loaded)."""
        self.last_flags = self.state.flags.numpy()
        self.wall_net_before = int(self.last_flags[FLAG_NETTED])  # the run's count so far
        self.steps_before = int(self.state.step_count.numpy()[0])

    def reset_overflow(self) -> None:
        """Clear the neighbour searches' overflow flags (after a checkpoint is loaded)."""
        for flag in self.overflow_flags:
            flag.zero_()

    def check(self) -> None:
        """Raise :class:`SimulationError` if a flag is up (one host read of the flags)."""
        flags = self.last_flags = self.state.flags.numpy()
        overflow = any(int(f.numpy()[0]) for f in self.overflow_flags)
        netted = int(flags[FLAG_NETTED]) - self.wall_net_before
        breached = netted > WALL_NET_MIN and netted > self.wall_net_limit(self.steps_in_frame())  # the read only where it can matter
        if flags[FLAG_NONFINITE] or flags[FLAG_OUTSIDE] or flags[FLAG_DT_COLLAPSE] or overflow or breached:
            raise SimulationError(self.describe(flags, netted if breached else 0))

    def describe(self, flags, netted: int = 0) -> str:
        """What went wrong, where and when, from the flags and one read of the particles."""
        s, m = self.state, self.model
        t = float(s.sim_time.numpy()[0])
        step = int(s.step_count.numpy()[0])
        where = ""
        bad = int(flags[FLAG_BAD_PARTICLE])
        x = s.x.numpy()[: s.count]
        lo = np.asarray(m.domain_lo) - 2.0 * m.support
        hi = np.asarray(m.domain_hi) + 2.0 * m.support
        # the drift kernel's escape test: non-periodic axes, open (outflow) faces excepted
        below = (x < lo) & ~np.asarray(m.open_lo) & ~np.asarray(m.periodic)
        above = (x > hi) & ~np.asarray(m.open_hi) & ~np.asarray(m.periodic)
        dom_lo, dom_hi = np.asarray(m.domain_lo), np.asarray(m.domain_hi)
        leaving = ((x < dom_lo) & np.asarray(m.open_lo) | (x > dom_hi) & np.asarray(m.open_hi)).any(axis=1)
        outside = (~np.isfinite(x).all(axis=1)) | ((below | above).any(axis=1) & ~leaving)
        flags = np.array(flags).copy()
        if flags[FLAG_OUTSIDE]:
            flags[FLAG_OUTSIDE] = max(int(outside.sum()), 1)
        if flags[FLAG_NONFINITE]:
            u = s.v_half.numpy()[: s.count]
            flags[FLAG_NONFINITE] = max(int((~np.isfinite(x).all(axis=1) | ~np.isfinite(u).all(axis=1)).sum()), 1)
        if flags[FLAG_DT_COLLAPSE] and not (flags[FLAG_NONFINITE] or flags[FLAG_OUTSIDE]) and s.count:
            a = s.accel.numpy()[: s.count]
            mag = np.where(np.isfinite(a).all(axis=1), np.linalg.norm(np.nan_to_num(a), axis=1), np.inf)
            bad = int(np.argmax(mag))  # the particle with the largest acceleration set the small step
        if netted and not (flags[FLAG_NONFINITE] or flags[FLAG_OUTSIDE]):
            bad = int(flags[FLAG_NETTED_PARTICLE])
        if 0 <= bad < s.count:
            xb = x[bad]
            where = f" (particle {int(s.ids.numpy()[bad])} at ({xb[0]:.4g}, {xb[1]:.4g}, {xb[2]:.4g}) m)"
        if flags[FLAG_NONFINITE]:
            what = f"{int(flags[FLAG_NONFINITE])} particles got non-finite positions or velocities{where}"
        elif flags[FLAG_OUTSIDE]:
            what = f"{int(flags[FLAG_OUTSIDE])} particles left the domain through a wall{where}"
        elif netted:
            what = (f"the walls no longer hold the fluid: {netted} particle-steps were stopped at a wall's first layer in "
                    f"{self.steps_in_frame()} steps (more than {1000 * WALL_NET_LIMIT:g} in 1,000 of the {s.count} particles a step){where}")
        elif flags[FLAG_DT_COLLAPSE]:
            what = f"the time step fell below solver.min_dt = {self.min_dt:g} s (speeds or accelerations exploded; largest acceleration{where})"
        else:
            what = "particles clumped beyond the neighbour-list capacity"
        return unstable_message(what, step, t, self.cfl)
