"""The run's health: the detector's flags read on the host, and the one-line failure messages.

The drift kernel (solver/advection.py) raises device flags for non-finite positions or
velocities, particles escaping through a wall and a collapsing time step; the neighbour searches
raise an overflow flag. :class:`HealthCheck` reads them every few steps and at each frame end and
turns them into a :class:`SimulationError` whose message says what, where, when and what to change.
"""

from __future__ import annotations

import numpy as np

from .advection import FLAG_BAD_PARTICLE, FLAG_DT_COLLAPSE, FLAG_NONFINITE, FLAG_OUTSIDE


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

    def reset_overflow(self) -> None:
        """Clear the neighbour searches' overflow flags (after a checkpoint is loaded)."""
        for flag in self.overflow_flags:
            flag.zero_()

    def check(self) -> None:
        """Raise :class:`SimulationError` if a flag is up (one host read of the flags)."""
        flags = self.state.flags.numpy()
        overflow = any(int(f.numpy()[0]) for f in self.overflow_flags)
        if flags[FLAG_NONFINITE] or flags[FLAG_OUTSIDE] or flags[FLAG_DT_COLLAPSE] or overflow:
            raise SimulationError(self.describe(flags))

    def describe(self, flags) -> str:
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
        if 0 <= bad < s.count:
            xb = x[bad]
            where = f" (particle {int(s.ids.numpy()[bad])} at ({xb[0]:.4g}, {xb[1]:.4g}, {xb[2]:.4g}) m)"
        if flags[FLAG_NONFINITE]:
            what = f"{int(flags[FLAG_NONFINITE])} particles got non-finite positions or velocities{where}"
        elif flags[FLAG_OUTSIDE]:
            what = f"{int(flags[FLAG_OUTSIDE])} particles left the domain through a wall{where}"
        elif flags[FLAG_DT_COLLAPSE]:
            what = f"the time step fell below solver.min_dt = {self.min_dt:g} s (speeds or accelerations exploded; largest acceleration{where})"
        else:
            what = "particles clumped beyond the neighbour-list capacity"
        return unstable_message(what, step, t, self.cfl)
